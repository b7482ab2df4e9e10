//! Every time jet against central finite differences along simulated trajectories, and
//! the open-loop energy balance Ḣ = uᵀq̇2 (Lemma 3).

use nalgebra::SVector;

use flexjoint::control::rigid::RigidPart;
use flexjoint::control::{Controller, ControllerKind, Output, Signals};
use flexjoint::engine::continuous::{Ending, Integrator, integrate};
use flexjoint::engine::{Engine, EngineKind, Rk4Engine};
use flexjoint::reference::{Jet, Reference};
use flexjoint::robot::{FlexibleJointRobot, Plane, Plant, State};

use crate::util::{Kept, SETS, arm2, arm3, continuous, trajectory};

/// max_k |x_k − fd_k| / max_k |x_k| over the interior samples, where fd is the
/// fourth-order central difference of `value` over neighbouring samples.
fn worst<const N: usize, F, G>(samples: &[Kept<N>], h: f64, value: F, derivative: G) -> f64
where
    F: Fn(&Kept<N>) -> SVector<f64, N>,
    G: Fn(&Kept<N>) -> SVector<f64, N>,
{
    let scale = samples
        .iter()
        .map(|s| derivative(s).amax())
        .fold(0.0, f64::max);
    samples
        .windows(5)
        .map(|w| {
            let fd =
                ((value(&w[3]) - value(&w[1])) * 8.0 - (value(&w[4]) - value(&w[0]))) / (12.0 * h);
            (fd - derivative(&w[2])).amax() / scale
        })
        .fold(0.0, f64::max)
}

fn check_jets<const N: usize>(
    robot: &FlexibleJointRobot<N>,
    gains: &flexjoint::control::Gains<N>,
    h: f64,
    label: &str,
) {
    // Steps no longer than the sampling interval, so that the samples are as smooth as
    // the true solution (with long steps the error per step, ~rtol, shows up in the
    // differences, amplified by K/D).
    let mut scenario = continuous(robot, gains, ControllerKind::Passivity, 1.0, 1.0 / h);
    scenario.timing.integrator.h_max = h;
    let samples = trajectory(&scenario);
    let motion = |s: &Kept<N>| robot.link_motion(&s.state);
    let rigid = |s: &Kept<N>| RigidPart::new(robot, &gains.rigid, &s.reference, &s.state);
    let checks = [
        (
            "a1 = q̈1",
            worst(&samples, h, |s| s.state.dq1, |s| motion(s).a1),
        ),
        (
            "j1 = q1⁽³⁾",
            worst(&samples, h, |s| motion(s).a1, |s| motion(s).j1),
        ),
        (
            "u̇_R",
            worst(&samples, h, |s| rigid(s).u_r[0], |s| rigid(s).u_r[1]),
        ),
        (
            "ü_R",
            worst(&samples, h, |s| rigid(s).u_r[1], |s| rigid(s).u_r[2]),
        ),
        (
            "ṡ1",
            worst(&samples, h, |s| rigid(s).s1[0], |s| rigid(s).s1[1]),
        ),
    ];
    for (name, error) in checks {
        assert!(
            error < 1e-6,
            "{label}: {name} differs from its finite difference by {error:e} (relative)"
        );
    }
}

#[test]
fn jets_of_the_planar_arm_match_finite_differences() {
    for (set, h) in SETS.iter().zip([1e-4, 2e-5]) {
        let (robot, gains) = arm2(set, Plane::Vertical);
        check_jets(&robot, &gains, h, &format!("arm2, K = {set:?}"));
    }
}

#[test]
fn jets_of_the_spatial_chain_match_finite_differences() {
    let (robot, gains) = arm3(Plane::Horizontal);
    check_jets(&robot, &gains, 2e-5, "arm3");
}

/// A torque that depends on time only, u_i = 0.05 sin(3t + i), with time as its
/// internal state; its "Lyapunov function" is the plant's energy H with the rate Lemma 3
/// states, Ḣ = uᵀq̇2, so the integrator's quadrature checks the balance.
struct OpenLoop<'a, const N: usize, P: Plant<N>>(&'a P);

impl<const N: usize, P: Plant<N>> Controller<N> for OpenLoop<'_, N, P> {
    fn state_len(&self) -> usize {
        1
    }

    fn control(&self, _: &Jet<N>, x: &State<N>, z: &[f64], z_dot: &mut [f64]) -> Output<N> {
        z_dot[0] = 1.0;
        let u = SVector::<f64, N>::from_fn(|i, _| 0.05 * (3.0 * z[0] + i as f64).sin());
        let zero = SVector::zeros();
        Output {
            u,
            signals: Signals {
                q1_error: zero,
                s1: zero,
                u_r: zero,
                q2d: None,
                s2: None,
                e2: None,
                lyapunov: self.0.energy(x),
                lyapunov_rate: u.dot(&x.dq2),
            },
        }
    }
}

fn check_energy<const N: usize, P: Plant<N>>(plant: &P, start: State<N>, label: &str) {
    let h0 = plant.energy(&start);
    let mut worst = 0.0f64;
    let mut scale = h0.abs();
    let mut on_sample = |_: f64, y: &[f64]| {
        let h = plant.energy(&State::read_from(y));
        scale = scale.max(h.abs());
        worst = worst.max((h - h0 - y[4 * N + 1]).abs());
        true
    };
    let integrator = Integrator {
        rtol: 1e-12,
        atol: 1e-14,
        h_max: 1e-4,
        ..Integrator::default()
    };
    let ending = integrate(
        plant,
        &OpenLoop(plant),
        &Reference::paper(),
        &start,
        &[0.0],
        1e-2,
        300,
        &integrator,
        &mut on_sample,
        &|| false,
    );
    assert_eq!(ending, Ending::Completed);
    assert!(
        worst <= 1e-9 * scale,
        "{label}: H(t) − H(0) − ∫uᵀq̇2 reaches {worst:e} (energy scale {scale:e})"
    );
}

#[test]
fn open_loop_energy_balance_holds() {
    for set in SETS {
        let (robot, _) = arm2(&set, Plane::Vertical);
        let start = State {
            q1: SVector::from([0.3, -0.5]),
            dq1: SVector::from([0.2, 0.1]),
            q2: SVector::from([0.35, -0.4]),
            dq2: SVector::zeros(),
        };
        check_energy(&robot, start, &format!("arm2, K = {set:?}"));
        check_energy(
            &robot.rigid(),
            State {
                q2: start.q1,
                dq2: start.dq1,
                ..start
            },
            "rigid arm2",
        );
    }
    let (robot, _) = arm3(Plane::Horizontal);
    check_energy(
        &robot,
        robot.rest_state(&SVector::from([0.2, -0.3, 0.9])),
        "arm3",
    );
}

/// Classic RK4 is fourth order: halving the step divides the error after 1 s by 2⁴.
#[test]
fn the_rk4_engine_is_fourth_order() {
    let (robot, _) = arm2(&SETS[0], Plane::Vertical);
    let start = robot.rest_state(&SVector::from([0.4, 0.3]));
    let u = SVector::from([0.1, -0.05]);
    let run = |dt: f64| {
        let mut engine = Rk4Engine::new(EngineKind::Analytic, robot.clone(), start, dt);
        for _ in 0..(1.0 / dt).round() as usize {
            engine.step(&u).unwrap();
        }
        engine.state()
    };
    let reference = run(1e-5);
    let errors: Vec<f64> = [1e-3, 5e-4, 2.5e-4]
        .iter()
        .map(|&dt| run(dt).max_difference(&reference))
        .collect();
    let order = (errors[1] / errors[2]).log2();
    assert!(
        (3.8..4.3).contains(&order),
        "observed order {order} (errors {errors:?})"
    );
}
