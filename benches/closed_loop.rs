//! Cost of the analytic core on the default 2-DOF arm (set B): one evaluation of each
//! law (the adaptive one (50) at its initial estimates), one sampled-data closed-loop
//! step (controller + one RK4 plant step), and a 10 s run at 1 kHz of the six
//! known-parameter laws.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};

mod common;

use flexjoint::control::ControllerKind;
use flexjoint::engine::{Engine, EngineKind, Rk4Engine};
use flexjoint::experiment::run;
use flexjoint::robot::Plant;

use common::scenario;

fn laws(c: &mut Criterion) {
    let mut group = c.benchmark_group("control");
    for kind in ControllerKind::ALL {
        let s = scenario(kind);
        let law = kind.build(&s.model, &s.gains);
        let jet = s.reference.jet(0.3);
        let mut z = vec![0.0; law.state_len()];
        law.initial_state(&mut z);
        let mut z_dot = z.clone();
        group.bench_function(kind.name(), |b| {
            b.iter(|| black_box(law.control(&jet, black_box(&s.start), &z, &mut z_dot)))
        });
    }
    group.finish();
}

fn plant(c: &mut Criterion) {
    let s = scenario(ControllerKind::Passivity);
    let u = nalgebra::Vector2::new(0.1, -0.2);
    c.bench_function("plant/derivative", |b| {
        b.iter(|| black_box(s.plant.derivative(black_box(&s.start), &u)))
    });
    c.bench_function("plant/link_motion", |b| {
        b.iter(|| black_box(s.plant.link_motion(black_box(&s.start))))
    });
}

fn step(c: &mut Criterion) {
    let mut group = c.benchmark_group("closed_loop_step");
    for kind in ControllerKind::ALL {
        let s = scenario(kind);
        let law = kind.build(&s.model, &s.gains);
        let mut engine = Rk4Engine::new(EngineKind::Analytic, s.plant.clone(), s.start, 1e-3);
        let mut z = vec![0.0; law.state_len()];
        law.initial_state(&mut z);
        let z0 = z.clone();
        let mut z_dot = z.clone();
        let mut t = 0.0;
        group.bench_function(kind.name(), |b| {
            b.iter(|| {
                let out = law.control(&s.reference.jet(t), &engine.state(), &z, &mut z_dot);
                z.iter_mut().zip(&z_dot).for_each(|(z, dz)| *z += 1e-3 * dz);
                engine.step(&out.u).unwrap();
                t += 1e-3;
                if t > 10.0 {
                    t = 0.0;
                    z.copy_from_slice(&z0);
                    engine = Rk4Engine::new(EngineKind::Analytic, s.plant.clone(), s.start, 1e-3);
                }
            })
        });
    }
    group.finish();
}

fn runs(c: &mut Criterion) {
    let scenarios: Vec<_> = ControllerKind::ALL
        .into_iter()
        .filter(|&k| k != ControllerKind::AdaptiveBackstepping)
        .map(scenario)
        .collect();
    let mut group = c.benchmark_group("run");
    group.sample_size(10);
    group.bench_function("all_six_10s_1kHz", |b| {
        b.iter(|| {
            for s in &scenarios {
                black_box(run(s, &mut ()).unwrap());
            }
        })
    });
    group.finish();
}

criterion_group!(benches, laws, plant, step, runs);
criterion_main!(benches);
