//! The two adaptive methods of continuous mode: where both complete they give the same
//! trajectory, and the per-run choice between them follows the stiffness index ρ·T.

use nalgebra::SVector;

use flexjoint::control::{Controller, ControllerKind, Output, Signals};
use flexjoint::engine::continuous::{
    Ending, Integrator, Method, RADAU_CAPACITY, STIFFNESS_INDEX_LIMIT, Stiffness, integrate,
    jacobian,
};
use flexjoint::experiment::{Scenario, stiffness};
use flexjoint::reference::{Jet, Reference};
use flexjoint::robot::{FlexibleJointRobot, Plane, Plant, State};

use crate::util::{FLEXIBLE, SET_B, arm2, continuous, trajectory};

/// max over the samples of |y_a − y_b|∞ / max |y_b|∞, plant state and controller state.
fn trajectory_gap<const N: usize>(scenario: &Scenario<N>, a: Method, b: Method) -> f64 {
    let run = |method: Method| {
        let mut s = scenario.clone();
        s.timing.integrator.method = method;
        trajectory(&s)
    };
    let (ya, yb) = (run(a), run(b));
    assert_eq!(ya.len(), yb.len(), "both complete the horizon");
    let flat = |k: &crate::util::Kept<N>| {
        let mut v = vec![0.0; 4 * N];
        k.state.write_to(&mut v);
        v.extend(&k.z);
        v
    };
    let scale = yb
        .iter()
        .flat_map(&flat)
        .fold(0.0, |m: f64, v| m.max(v.abs()));
    ya.iter()
        .zip(&yb)
        .flat_map(|(p, q)| {
            flat(p)
                .into_iter()
                .zip(flat(q))
                .map(|(x, y)| (x - y).abs())
                .collect::<Vec<_>>()
        })
        .fold(0.0, f64::max)
        / scale
}

fn stiff(k: f64) -> (FlexibleJointRobot<2>, flexjoint::control::Gains<2>) {
    arm2(&[SET_B[0] * k, SET_B[1] * k], Plane::Horizontal)
}

/// Dormand–Prince and Radau IIA agree to 1e-6 (relative to the largest entry) on every
/// flexible law at K = diag(400, 450) over 0.2 s, the adaptive law (45 entries, the
/// 64-entry array) at K = diag(1, 4), and all but (25) at 100 times diag(400, 450) over
/// 0.05 s, at rtol 1e-11. Before Radau got per-entry tolerances its requested rtol ended
/// near 1e-3 and the gap was ~1e-4. (The full horizons are the continuity sweep's, in
/// `flexjoint paper`.)
#[test]
fn explicit_and_implicit_methods_agree_where_both_complete() {
    let cases = [
        (SET_B, FLEXIBLE.to_vec(), 0.2),
        (
            crate::util::SET_A,
            vec![ControllerKind::AdaptiveBackstepping],
            0.2,
        ),
        (
            [SET_B[0] * 100.0, SET_B[1] * 100.0],
            // (25) at 100 K₀ has a nearly undamped mode at ~6e5 1/s: too long a test.
            FLEXIBLE
                .into_iter()
                .filter(|c| *c != ControllerKind::Backstepping)
                .collect(),
            0.05,
        ),
    ];
    for (stiffness, laws, duration) in cases {
        let (robot, gains) = arm2(&stiffness, Plane::Horizontal);
        for law in laws {
            let scenario = continuous(&robot, &gains, law, duration, 1000.0);
            let gap = trajectory_gap(&scenario, Method::Radau5, Method::Dop853);
            assert!(
                gap <= 1e-6,
                "{} at K = {stiffness:?}: Radau and Dormand–Prince differ by {gap:e}",
                law.equation()
            );
        }
    }
}

/// The choice: Radau above the stiffness index limit (within its capacity, with an exact
/// Jacobian), Dormand–Prince below it; an explicit method stays whatever the loop. On
/// arm2 at set B the static laws' Jacobians are exact and the adaptive law's is not, so
/// `auto` integrates 20 s of the adaptive law explicitly.
#[test]
fn the_method_is_chosen_by_the_stiffness_index() {
    let auto = Integrator {
        method: Method::Auto,
        ..Integrator::default()
    };
    let loop_of = |len: usize, exact: bool| Stiffness {
        rate: 1e3,
        len,
        exact,
    };
    let limit = STIFFNESS_INDEX_LIMIT / 1e3;
    assert_eq!(auto.choice(&loop_of(9, true), 0.5 * limit), Method::Dop853);
    assert_eq!(auto.choice(&loop_of(9, true), 2.0 * limit), Method::Radau5);
    assert_eq!(
        auto.choice(&loop_of(RADAU_CAPACITY + 1, true), 2.0 * limit),
        Method::Dop853
    );
    assert_eq!(auto.choice(&loop_of(9, false), 2.0 * limit), Method::Dop853);
    for explicit in [Method::Dop853, Method::Radau5] {
        let fixed = Integrator {
            method: explicit,
            ..Integrator::default()
        };
        for stiffness in [loop_of(9, true), loop_of(9, false)] {
            assert_eq!(fixed.choice(&stiffness, 2.0 * limit), explicit);
            assert_eq!(fixed.choice(&stiffness, 0.5 * limit), explicit);
        }
    }
    let (robot, gains) = arm2(&SET_B, Plane::Horizontal);
    for (law, exact, len) in [
        (ControllerKind::Passivity, true, 9),
        (ControllerKind::AdaptiveBackstepping, false, 45),
    ] {
        let loop_ = stiffness(&continuous(&robot, &gains, law, 20.0, 1000.0));
        assert_eq!((loop_.exact, loop_.len), (exact, len), "{}", law.name());
        assert!(loop_.rate * 20.0 > STIFFNESS_INDEX_LIMIT, "{}", law.name());
        let method = if exact {
            Method::Radau5
        } else {
            Method::Dop853
        };
        assert_eq!(auto.choice(&loop_, 20.0), method, "{}", law.name());
    }
}

/// No torque: the plant alone, whose energy H is constant.
struct Free;

impl<const N: usize> Controller<N> for Free {
    fn control(&self, _: &Jet<N>, _: &State<N>, _: &[f64], _: &mut [f64]) -> Output<N> {
        let zero = SVector::zeros();
        Output {
            u: zero,
            signals: Signals {
                q1_error: zero,
                s1: zero,
                u_r: zero,
                q2d: None,
                s2: None,
                e2: None,
                lyapunov: 0.0,
                lyapunov_rate: 0.0,
            },
        }
    }
}

/// H(T)/H(0) − 1 of the free arm at K = k·diag(400, 450) over `duration` s from the
/// links at rest and the motors deflected by 0.01 rad: the fast elastic mode alone
/// carries almost all of H, undamped.
fn energy_change(k: f64, method: Method, rtol: f64, duration: f64) -> f64 {
    let (robot, _) = stiff(k);
    let mut start = State::<2>::read_from(&[0.0; 8]);
    start.q1 = SVector::from([0.3, -0.2]);
    start.q2 = start.q1 + SVector::from([0.01, -0.01]);
    let h0 = robot.energy(&start);
    let mut last = h0;
    let mut on_sample = |_: f64, y: &[f64]| {
        last = robot.energy(&State::read_from(y));
        true
    };
    let integrator = Integrator {
        method,
        rtol,
        atol: rtol * 1e-2,
        ..Integrator::default()
    };
    let ending = integrate(
        &robot,
        &Free,
        &Reference::paper(),
        &start,
        &[],
        duration / 10.0,
        10,
        &integrator,
        &mut on_sample,
        &|| false,
    );
    assert_eq!(ending, Ending::Completed);
    last / h0 - 1.0
}

/// Radau IIA's numerical damping of an undamped fast mode. The free arm at
/// K = 1e4·K₀ keeps its energy in truth; over 1 s (≈ 1600 periods of its fast mode)
/// Dormand–Prince at rtol 1e-9 changes it by −1.5e-6, Radau by −7.7e-6 at rtol 1e-9,
/// −3.3e-4 at 1e-7 and −1.3e-2 at 1e-5: the L-stable method damps the oscillation it
/// steps over, the error control keeps that proportional to the tolerance. Checked here
/// over 0.2 s at rtol 1e-7 (the continuity sweep's tolerance).
#[test]
fn radau_damps_an_undamped_fast_mode_by_a_tolerance_sized_amount() {
    let explicit = energy_change(1e4, Method::Dop853, 1e-9, 0.2);
    let implicit = energy_change(1e4, Method::Radau5, 1e-7, 0.2);
    assert!(explicit.abs() < 2e-6, "Dormand–Prince: {explicit:e}");
    assert!(
        (-1e-3..-1e-5).contains(&implicit),
        "Radau at rtol 1e-7: H(T)/H(0) − 1 = {implicit:e}"
    );
}

/// ∂ẏ/∂y of the closed loop by automatic differentiation equals central differences to
/// 1e-6 of each row's largest entry, for every law with a dual form (all built-ins but
/// the adaptive one) at both stiffness sets, off the reference with moving links and
/// motors; the adaptive law falls back to forward differences, the documented default.
#[test]
fn the_jacobian_by_automatic_differentiation_matches_central_differences() {
    for stiffness in [crate::util::SET_A, SET_B] {
        let (robot, gains) = arm2(&stiffness, Plane::Vertical);
        let reference = Reference::paper();
        let t = 0.3;
        let mut x = Scenario::paper_start(&robot, &reference);
        x.dq1 = SVector::from([0.4, -0.7]);
        x.q2 += SVector::from([0.02, -0.01]);
        x.dq2 = SVector::from([-0.3, 0.9]);
        for law in ControllerKind::ALL {
            let controller = law.build(&robot, &gains);
            let rigid = robot.rigid();
            let plant: &dyn Plant<2> = if law.is_rigid() { &rigid } else { &robot };
            let nz = controller.state_len();
            let mut z = vec![0.0; nz];
            controller.initial_state(&mut z);
            for (i, v) in z.iter_mut().enumerate() {
                *v += 0.01 * (i as f64 + 1.0).sin();
            }
            let ad = jacobian(plant, controller.as_ref(), &reference, t, &x, &z);
            if law == ControllerKind::AdaptiveBackstepping {
                assert!(!ad.exact, "the adaptive law has no dual form");
                continue;
            }
            assert!(ad.exact, "{} has a dual form", law.name());
            let len = 4 * 2 + nz + 1;
            let flow = |y: &[f64]| -> Vec<f64> {
                let x = State::<2>::read_from(y);
                let mut dz = vec![0.0; nz];
                let out = controller.control(&reference.jet(t), &x, &y[8..8 + nz], &mut dz);
                let mut dy = vec![0.0; 8];
                plant.derivative(&x, &out.u).write_to(&mut dy);
                dy.extend(dz);
                dy.push(out.signals.lyapunov_rate);
                dy
            };
            let mut y = vec![0.0; len];
            x.write_to(&mut y);
            y[8..8 + nz].copy_from_slice(&z);
            for col in 0..len {
                let h = 1e-5 * y[col].abs().max(1.0);
                let (mut plus, mut minus) = (y.clone(), y.clone());
                plus[col] += h;
                minus[col] -= h;
                let (fp, fm) = (flow(&plus), flow(&minus));
                for row in 0..len {
                    let central = (fp[row] - fm[row]) / (2.0 * h);
                    let scale = (0..len)
                        .map(|k| ad.matrix[(row, k)].abs())
                        .fold(1e-9, f64::max);
                    let gap = (ad.matrix[(row, col)] - central).abs() / scale;
                    assert!(
                        gap <= 1e-6,
                        "{} at K = {stiffness:?}: ∂ẏ{row}/∂y{col} = {} by AD, {central} by central differences ({gap:e} of the row)",
                        law.name(),
                        ad.matrix[(row, col)]
                    );
                }
            }
        }
    }
}
