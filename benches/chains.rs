//! Cost against the number of joints: for the generated spatial chains of 1 to 7 joints
//! (tests/util/chain.rs, set "stiff", horizontal plane), the per-step cost of the plant
//! derivative, of (28) and (24), of one sampled closed-loop step of (28) (law + one RK4
//! step of 1 ms), and of a bare mj_step of the chain's Spong MJCF (2n dofs, n tendons),
//! all timed interleaved in one run, with the exponent of cost against n fitted over
//! n = 2 … 7. The table printed is the README's.

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::SVector;

#[path = "../tests/util/chain.rs"]
mod chain;

use flexjoint::control::{ControllerKind, Gains};
use flexjoint::engine::mujoco::MujocoEngine;
use flexjoint::engine::{Engine, EngineKind, Rk4Engine};
use flexjoint::experiment::Scenario;
use flexjoint::reference::Reference;
use flexjoint::robot::mjcf::{self, Variant};
use flexjoint::robot::{Description, FlexibleJointRobot, Plane, Plant};

/// One chain, ready to time.
struct Subject<const N: usize> {
    description: Description,
    robot: FlexibleJointRobot<N>,
    gains: Gains<N>,
    reference: Reference<N>,
}

impl<const N: usize> Subject<N> {
    fn new() -> Subject<N> {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("bench-chain{N}"));
        let description = Description::load(&chain::write_chain(&dir, N)).unwrap();
        std::fs::write(
            mjcf::path(&description, Variant::Spong),
            mjcf::generate(&description, Variant::Spong),
        )
        .unwrap();
        let robot = description
            .robot::<N>(Plane::Horizontal, &description.stiffness_sets[1].stiffness)
            .unwrap();
        let gains = Gains::new(&robot, &description.gains).unwrap();
        let reference = Reference::Sinusoid {
            center: SVector::zeros(),
            amplitude: SVector::repeat(0.3),
            frequency: SVector::from_fn(|i, _| 1.0 + 0.2 * i as f64),
        };
        Subject {
            description,
            robot,
            gains,
            reference,
        }
    }

    fn mujoco(&self) -> MujocoEngine<N> {
        MujocoEngine::for_run(
            &self.description,
            Plane::Horizontal,
            &self.description.stiffness_sets[1].stiffness,
            1e-3,
            &[],
            &self.start(),
        )
        .unwrap()
    }

    fn start(&self) -> flexjoint::robot::State<N> {
        Scenario::paper_start(&self.robot, &self.reference)
    }

    /// Seconds per call of each piece, timed over `steps` calls, in the order of
    /// [`PIECES`].
    fn time(&self, steps: usize) -> [f64; 5] {
        let x = self.start();
        let u = SVector::<f64, N>::repeat(0.01);
        let each = |f: &mut dyn FnMut(usize)| {
            let start = Instant::now();
            for k in 0..steps {
                f(k);
            }
            start.elapsed().as_secs_f64() / steps as f64
        };
        let law = |kind: ControllerKind| kind.build(&self.robot, &self.gains);
        let (passivity, decoupling) = (
            law(ControllerKind::Passivity),
            law(ControllerKind::Decoupling),
        );
        let jet = self.reference.jet(0.3);
        let plant = each(&mut |_| {
            black_box(self.robot.derivative(black_box(&x), &u));
        });
        let p = each(&mut |_| {
            black_box(passivity.control(&jet, black_box(&x), &[], &mut []));
        });
        let d = each(&mut |_| {
            black_box(decoupling.control(&jet, black_box(&x), &[], &mut []));
        });
        let mut engine = Rk4Engine::new(EngineKind::Analytic, self.robot.clone(), x, 1e-3);
        let step = each(&mut |k| {
            let out = passivity.control(
                &self.reference.jet(k as f64 * 1e-3),
                &engine.state(),
                &[],
                &mut [],
            );
            engine.step(&out.u).unwrap();
        });
        let mut mujoco = self.mujoco();
        let mj = each(&mut |_| {
            mujoco.step(black_box(&u)).unwrap();
        });
        [plant, p, d, step, mj]
    }
}

const PIECES: [&str; 5] = [
    "plant derivative",
    "(28) law",
    "(24) law",
    "(28) closed-loop step",
    "bare mj_step",
];

/// Median over `rounds` interleaved rounds of every chain's timings, µs.
fn table(rounds: usize, steps: usize) -> Vec<[f64; 5]> {
    macro_rules! subjects {
        ($($n:literal),*) => { vec![$(Box::new(move |s: usize| Subject::<$n>::new().time(s)) as Box<dyn Fn(usize) -> [f64; 5]>),*] };
    }
    let chains = subjects!(1, 2, 3, 4, 5, 6, 7);
    let mut samples = vec![Vec::new(); chains.len()];
    for _ in 0..rounds {
        for (n, time) in chains.iter().enumerate() {
            samples[n].push(time(steps));
        }
    }
    samples
        .into_iter()
        .map(|mut s| {
            std::array::from_fn(|k| {
                s.sort_by(|a, b| a[k].total_cmp(&b[k]));
                s[s.len() / 2][k] * 1e6
            })
        })
        .collect()
}

/// The least-squares slope of log(cost) against log(n) over n = 2 … 7.
fn exponent(costs: &[f64]) -> f64 {
    let points: Vec<(f64, f64)> = costs
        .iter()
        .enumerate()
        .skip(1)
        .map(|(i, c)| (((i + 1) as f64).ln(), c.ln()))
        .collect();
    let m = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (sx / m, sy / m);
    let (num, den) = points.iter().fold((0.0, 0.0), |(a, b), p| {
        (a + (p.0 - mx) * (p.1 - my), b + (p.0 - mx).powi(2))
    });
    num / den
}

fn chains(c: &mut Criterion) {
    let rows = table(7, 2000);
    println!("| n | {} | (28) step / mj_step |", PIECES.join(" | "));
    println!("|---|{}---|", "---|".repeat(PIECES.len()));
    for (i, r) in rows.iter().enumerate() {
        let cells: Vec<String> = r.iter().map(|v| format!("{v:.3}")).collect();
        println!("| {} | {} | {:.2} |", i + 1, cells.join(" | "), r[3] / r[4]);
    }
    let exponents: Vec<String> = (0..PIECES.len())
        .map(|k| {
            format!(
                "{:.2}",
                exponent(&rows.iter().map(|r| r[k]).collect::<Vec<_>>())
            )
        })
        .collect();
    println!("| exponent (n = 2 … 7) | {} | |", exponents.join(" | "));

    let seven = Subject::<7>::new();
    let mut group = c.benchmark_group("chain7");
    let x = seven.start();
    let law = ControllerKind::Passivity.build(&seven.robot, &seven.gains);
    let jet = seven.reference.jet(0.3);
    group.bench_function("plant_derivative", |b| {
        b.iter(|| {
            black_box(
                seven
                    .robot
                    .derivative(black_box(&x), &SVector::repeat(0.01)),
            )
        })
    });
    group.bench_function("passivity", |b| {
        b.iter(|| black_box(law.control(&jet, black_box(&x), &[], &mut [])))
    });
    let mut mujoco = seven.mujoco();
    group.bench_function("bare_mj_step", |b| {
        b.iter(|| mujoco.step(black_box(&SVector::repeat(0.01))).unwrap())
    });
    group.finish();
}

/// The Panda (models/panda.toml, set "nominal", meshes in its MJCF): one 1 ms control
/// period of (28) on each engine against a bare mj_step of the same MJCF; × 10⁴ is the
/// cost of one 10 s run.
fn panda(c: &mut Criterion) {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/panda.toml");
    let d = Description::load(&model).unwrap();
    let k = &d.stiffness_sets[1].stiffness;
    let robot = d.robot::<7>(Plane::Horizontal, k).unwrap();
    let gains = Gains::new(&robot, &d.gains).unwrap();
    let reference =
        Reference::paper().about(&SVector::<f64, 7>::from_column_slice(&d.reference_center));
    let x = Scenario::paper_start(&robot, &reference);
    let law = ControllerKind::Passivity.build(&robot, &gains);
    let mujoco_at_start =
        || MujocoEngine::<7>::for_run(&d, Plane::Horizontal, k, 1e-3, &[], &x).unwrap();
    let mut group = c.benchmark_group("panda");
    let mut mujoco = mujoco_at_start();
    group.bench_function("bare_mj_step", |b| {
        b.iter(|| mujoco.step(black_box(&SVector::repeat(0.01))).unwrap())
    });
    // The closed loop runs on along the reference, period after period.
    let mut analytic = Rk4Engine::new(EngineKind::Analytic, robot.clone(), x, 1e-3);
    let mut t = 0.0;
    group.bench_function("analytic_period_28", |b| {
        b.iter(|| {
            let out = law.control(&reference.jet(t), &analytic.state(), &[], &mut []);
            analytic.step(&out.u).unwrap();
            t += 1e-3;
        })
    });
    let mut mujoco = mujoco_at_start();
    let mut t = 0.0;
    group.bench_function("mujoco_period_28", |b| {
        b.iter(|| {
            let out = law.control(&reference.jet(t), &mujoco.state(), &[], &mut []);
            mujoco.step(&out.u).unwrap();
            t += 1e-3;
        })
    });
    group.finish();
}

criterion_group!(benches, chains, panda);
criterion_main!(benches);
