//! MuJoCo for the benchmarks that compare with it: the default arm's Spong MJCF at
//! K = diag(400, 450), and the baseline every ratio is quoted against, a bare `mj_step`.

use std::hint::black_box;

use flexjoint::engine::Engine;
use flexjoint::engine::mujoco::{MujocoEngine, Setup};
use flexjoint::experiment::Scenario;
use flexjoint::robot::Plane;
use flexjoint::robot::mjcf::{self, Variant};

/// MuJoCo at the scenario's start and step.
pub fn engine(scenario: &Scenario<2>) -> MujocoEngine<2> {
    let description = super::common::description();
    let path = mjcf::path(&description, Variant::Spong);
    let joints = description.joint_names();
    let setup = Setup {
        path: &path,
        joints: &joints,
        plane: Plane::Horizontal,
        stiffness: &[400.0, 450.0],
        dt: scenario.timing.dt(),
        effects: &[],
    };
    MujocoEngine::new(&setup, &scenario.start).unwrap()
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
