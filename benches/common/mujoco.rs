//! MuJoCo for the benchmarks that compare with it: the default arm's Spong MJCF at
//! K = diag(400, 450), and the baseline every ratio is quoted against, a bare `mj_step`.

use std::hint::black_box;

use flexjoint::engine::Engine;
use flexjoint::engine::mujoco::MujocoEngine;
use flexjoint::experiment::Scenario;
use flexjoint::robot::Plane;

/// MuJoCo at the scenario's start and step.
pub fn engine(scenario: &Scenario<2>) -> MujocoEngine<2> {
    let description = super::common::description();
    MujocoEngine::for_run(
        &description,
        Plane::Horizontal,
        &[400.0, 450.0],
        scenario.timing.dt(),
        &[],
        &scenario.start,
    )
    .unwrap()
}

/// The baseline: the scenario's steps of a bare `mj_step` under a constant torque.
pub fn bare(scenario: &Scenario<2>) {
    let mut mujoco = engine(scenario);
    let u = nalgebra::Vector2::new(0.01, -0.02);
    for _ in 0..scenario.steps() {
        mujoco.step(black_box(&u)).unwrap();
    }
    black_box(mujoco.state());
}
