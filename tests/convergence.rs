//! Global tracking: every flexible-joint law drives |q̃1| below 1e-3 within 10 s from 20
//! seeded random starts (link errors up to 1 rad, velocities up to 1 rad/s, motor
//! deflections up to 0.1 rad per joint), at both stiffness sets, in continuous time.

use nalgebra::SVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use flexjoint::control::ControllerKind;
use flexjoint::engine::continuous::Integrator;
use flexjoint::robot::{Plane, State};

use crate::util::{SETS, arm2, continuous};

fn random_starts(kind: ControllerKind) {
    for set in SETS {
        let (robot, gains) = arm2(&set, Plane::Horizontal);
        let mut rng = ChaCha8Rng::seed_from_u64(1995);
        for trial in 0..20 {
            let mut scenario = continuous(&robot, &gains, kind, 10.0, 10.0);
            scenario.timing.integrator = Integrator::default();
            let mut draw =
                |bound: f64| SVector::<f64, 2>::from_fn(|_, _| rng.random_range(-bound..=bound));
            let q1 = scenario.reference.jet(0.0).position() + draw(1.0);
            let rest = robot.rest_state(&q1);
            scenario.start = State {
                q1,
                dq1: draw(1.0),
                q2: rest.q2 + draw(0.1),
                dq2: draw(1.0),
            };
            let outcome = flexjoint::experiment::run(&scenario, &mut ()).unwrap();
            let label = format!(
                "{} at K = {set:?}, start {trial} {:?}",
                kind.equation(),
                scenario.start
            );
            assert!(
                outcome.divergence.is_none(),
                "{label} diverged: {:?}",
                outcome.divergence
            );
            assert!(
                outcome.metrics.final_error < 1e-3,
                "{label}: |q̃1(10 s)| = {:e}",
                outcome.metrics.final_error
            );
        }
    }
}

#[test]
fn decoupling_24_from_random_starts() {
    random_starts(ControllerKind::Decoupling);
}

#[test]
fn backstepping_25_from_random_starts() {
    random_starts(ControllerKind::Backstepping);
}

#[test]
fn robustified_backstepping_26_from_random_starts() {
    random_starts(ControllerKind::BacksteppingRobust);
}

#[test]
fn lozano_brogliato_27_from_random_starts() {
    random_starts(ControllerKind::PassivityLb);
}

#[test]
fn modified_passivity_28_from_random_starts() {
    random_starts(ControllerKind::Passivity);
}
