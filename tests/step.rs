//! The plant step of sampled mode chosen from the robot (engine::step).

use flexjoint::control::ControllerKind;
use flexjoint::engine::step;
use flexjoint::experiment::{ForDof, Mode, Timing, dispatch};
use flexjoint::robot::{Description, Plane, Plant};

use crate::util;

struct Probe(Description, f64);

impl ForDof for Probe {
    type Output = ();
    fn call<const N: usize>(self) {
        let setup = flexjoint::study::Setup {
            description: self.0.clone(),
            ..util::study_setup("probe")
        };
        for set in self.0.default_stiffness_sets() {
            for dt in [1e-3, self.1] {
                let mut timing = Timing::paper(Mode::Sampled);
                timing.max_dt = dt;
                let request =
                    setup.request([ControllerKind::Passivity], vec![set.clone()], timing, 2.0);
                let scenario = match request.scenario::<N>(ControllerKind::Passivity, &set) {
                    Ok(s) => s,
                    Err(e) => {
                        println!("{}: {e}", self.0.name);
                        return;
                    }
                };
                let (h, rate) = step::stable_step(&scenario.plant, &[scenario.start]);
                let mut keep = util::Keep::<N>::default();
                let outcome = flexjoint::experiment::run(&scenario, &mut keep).unwrap();
                let k = &keep.0;
                let (mut drift, mut scale, mut work) = (0.0f64, 0.0f64, 0.0f64);
                let mut worst = 0.0f64;
                for w in k.windows(2) {
                    let (a, b) = (&w[0], &w[1]);
                    let du = a.output.u.dot(&(b.state.q2 - a.state.q2));
                    let d = scenario.plant.energy(&b.state) - scenario.plant.energy(&a.state) - du;
                    drift += d;
                    work += du.abs();
                    let e = scenario.plant.energy(&b.state);
                    scale = scale.max(e.abs());
                    worst = worst.max(drift.abs());
                }
                println!(
                    "{} {} dt {:.2e}: rate {rate:.0} stable {h:.2e} chosen {:.2e} | final err {:.2e} div {:?} | drift {drift:.3e} worst {worst:.3e} scale {scale:.3e} work {work:.3e} rel {:.2e}",
                    self.0.name,
                    set.name,
                    scenario.timing.dt(),
                    h / step::SAFETY,
                    outcome.metrics.final_error,
                    outcome.divergence.map(|d| (d.time, d.signal)),
                    worst / (scale + work)
                );
            }
        }
    }
}

#[test]
#[ignore]
fn probe() {
    let mut models: Vec<(Description, f64)> = vec![
        (util::description("arm2.toml"), 5e-4),
        (util::description("panda.toml"), 5e-4),
    ];
    for name in ["xarm7", "kinova", "ur5"] {
        match Description::load(std::path::Path::new(&format!("/tmp/pub/tomls/{name}.toml"))) {
            Ok(d) => models.push((d, 2e-4)),
            Err(e) => println!("{name}: {e}"),
        }
    }
    for (d, dt) in models {
        let dof = d.dof();
        dispatch(dof, Probe(d, dt));
    }
    let _ = Plane::Horizontal;
}
