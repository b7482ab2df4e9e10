//! Cost of the MCAP recording: a 10 s run at 1 kHz of (28) on the default arm, with and
//! without the recorder, and the bytes it writes per simulated second.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};

mod common;

use flexjoint::control::ControllerKind;
use flexjoint::engine::EngineKind;
use flexjoint::experiment::{Scenario, run};
use flexjoint::log::mcap::{McapLog, Provenance, RunInfo, RunLog};
use flexjoint::log::scene::Scene;
use flexjoint::robot::{Description, Plane};

fn setup() -> (Description, Scenario<2>) {
    (
        common::description(),
        common::scenario(ControllerKind::Passivity),
    )
}

fn record(description: &Description, scenario: &Scenario<2>, path: &Path) {
    let log = McapLog::create(path, description, &Provenance::default()).unwrap();
    let scene = Scene::new(description);
    let info = RunInfo {
        name: "passivity/B".into(),
        metadata: Default::default(),
        effects: (EngineKind::Analytic, vec![]),
        noise: false,
        plane: Plane::Horizontal,
        order: 0,
    };
    let mut recorder = RunLog::<2>::new(&log, &scene, info).unwrap();
    black_box(run(scenario, &mut recorder).unwrap());
    recorder.finish(&[]).unwrap();
    log.finish().unwrap();
}

fn logging(c: &mut Criterion) {
    let (description, scenario) = setup();
    let path = std::env::temp_dir().join("flexjoint-bench.mcap");
    record(&description, &scenario, &path);
    let bytes = std::fs::metadata(&path).unwrap().len();
    println!(
        "MCAP of one 10 s run at 1 kHz: {bytes} bytes, {:.0} bytes per simulated second",
        bytes as f64 / 10.0
    );

    // The machine's speed drifts between criterion's groups: measure the ratio on
    // interleaved pairs too.
    let mut ratios: Vec<f64> = (0..9)
        .map(|_| {
            let start = std::time::Instant::now();
            black_box(run(&scenario, &mut ()).unwrap());
            let plain = start.elapsed().as_secs_f64();
            let start = std::time::Instant::now();
            record(&description, &scenario, &path);
            start.elapsed().as_secs_f64() / plain
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    println!(
        "with MCAP / without, median of 9 interleaved pairs: {:.3}",
        ratios[4]
    );

    let mut group = c.benchmark_group("run_10s_1kHz_passivity");
    group.sample_size(10);
    group.bench_function("without_recording", |b| {
        b.iter(|| black_box(run(&scenario, &mut ()).unwrap()))
    });
    group.bench_function("with_mcap", |b| {
        b.iter(|| record(&description, &scenario, &path))
    });
    group.finish();
}

criterion_group!(benches, logging);
criterion_main!(benches);
