//! The adaptive backstepping law (50) of Section 4.2.1 along simulated trajectories in
//! continuous time, at both stiffness sets of arm.md: its Lyapunov function V_BBa (47)
//! with the true parameters, tracking with adaptation off, convergence from estimates
//! off by ±50 %, the projection set and the bounds on the estimates; and the mechanical
//! regressor against the chain's own dynamics.

use nalgebra::SVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use flexjoint::control::ControllerKind;
use flexjoint::control::adaptive::AdaptiveBackstepping;
use flexjoint::control::{Controller, Gains};
use flexjoint::robot::{BaseParameters, Chain, FlexibleJointRobot, Plane};

use crate::util::{Kept, SETS, arm2, arm3, continuous, trajectory};

/// The stated time within which |q̃1| < 1e-3 from estimates off by ±50 %, s.
const CONVERGENCE_TIME: f64 = 20.0;

/// A run of the adaptive law on `plant` with estimates from the plant's links scaled by
/// `scale`, and the law itself for the checks.
fn run(
    plant: &FlexibleJointRobot<2>,
    gains: &Gains<2>,
    scale: f64,
    duration: f64,
    rate: f64,
) -> (AdaptiveBackstepping<2>, Vec<Kept<2>>) {
    let mut scenario = continuous(plant, gains, ControllerKind::AdaptiveBackstepping, duration, rate);
    scenario.model = plant.with_link_scale(scale);
    let law = AdaptiveBackstepping::new(&scenario.model, gains);
    (law, trajectory(&scenario))
}

/// The time after which |q̃1| stays below `bound`.
fn settling_time(samples: &[Kept<2>], bound: f64) -> f64 {
    samples
        .iter()
        .rev()
        .find(|s| s.output.signals.q1_error.norm() >= bound)
        .map_or(0.0, |s| s.t)
}

/// (a) V̇_BBa = −q̃̇1ᵀB1q̃̇1 − q̃1ᵀΛ1²B1q̃1 − |q̃2|² − |e2|² with the plant's true parameters,
/// from estimates off by +50 % and −50 % (projection inactive): V_BBa(t) − V_BBa(0) and
/// the integrated bound agree to integration accuracy, 1e-7 of V_BBa(0).
#[test]
fn v_bba_derivative_is_the_stated_bound() {
    for set in SETS {
        let (plant, gains) = arm2(&set, Plane::Horizontal);
        for scale in [1.5, 0.5] {
            let (law, samples) = run(&plant, &gains, scale, 1.0, 200.0);
            let label = format!("K = {set:?}, estimates × {scale}");
            let v = |s: &Kept<2>| law.lyapunov(&plant.chain, &s.state, &s.z, &s.output.signals);
            let v0 = v(&samples[0]);
            for s in &samples {
                let [d2, d5] = law.estimated_det(&s.state.q1, &s.z);
                assert!(
                    d2.min(d5) > 2.0 * gains.adaptive.det_bound,
                    "{label}: the projection acts at t = {}",
                    s.t
                );
                let residual = (v(s) - v0 - s.lyapunov_integral.unwrap()).abs() / v0;
                assert!(
                    residual < 1e-7,
                    "{label}, t = {}: V_BBa(t) − V_BBa(0) − ∫V̇ = {residual:e} V_BBa(0)",
                    s.t
                );
                assert!(s.output.signals.lyapunov_rate <= 0.0);
            }
        }
    }
}

/// (b) With the true parameters and adaptation off (Γ = 0) it is a known-parameter
/// law: |q̃1(10 s)| < 1e-4 from arm.md's start, and its V_BBa decreases as stated.
#[test]
fn with_true_parameters_and_no_adaptation_it_tracks() {
    for set in SETS {
        let (plant, mut gains) = arm2(&set, Plane::Horizontal);
        gains.adaptive.gamma = [0.0; 5];
        let scenario = continuous(&plant, &gains, ControllerKind::AdaptiveBackstepping, 10.0, 100.0);
        let outcome = flexjoint::experiment::run(&scenario, &mut ()).unwrap();
        assert!(outcome.divergence.is_none(), "K = {set:?}: {:?}", outcome.divergence);
        let error = outcome.metrics.final_error;
        assert!(error < 1e-4, "K = {set:?}: |q̃1(10 s)| = {error:e}");
        let residual = outcome.metrics.lyapunov_residual.unwrap();
        assert!(residual < 1e-7, "K = {set:?}: V_BBa − ∫V̇ reaches {residual:e} V(0)");
    }
}

/// (c), (d) From estimates off by +50 % and −50 %, |q̃1| < 1e-3 within
/// [`CONVERGENCE_TIME`] at both stiffness sets; the estimates never leave the projection
/// set (estimated D̄ ≥ δ) and stay in the ball that V_BBa(t) ≤ V_BBa(0) implies:
/// ½|θ̂i − θi*|²/Γi ≤ V_BBa(0) for each group.
#[test]
fn converges_from_estimates_off_by_half_and_keeps_them_bounded() {
    for set in SETS {
        let (plant, gains) = arm2(&set, Plane::Horizontal);
        for scale in [1.5, 0.5] {
            let (law, samples) = run(&plant, &gains, scale, CONVERGENCE_TIME, 20.0);
            let label = format!("K = {set:?}, estimates × {scale}");
            let settled = settling_time(&samples, 1e-3);
            let end = samples.last().unwrap();
            eprintln!("{label}: |q̃1| < 1e-3 from t = {settled} s, |q̃1(end)| = {:e}", end.output.signals.q1_error.norm());
            assert!(
                settled < CONVERGENCE_TIME - 1.0,
                "{label}: |q̃1| ≥ 1e-3 until t = {settled} s"
            );
            let truth = law.estimates_of(&plant.chain);
            let v0 = law.lyapunov(&plant.chain, &samples[0].state, &samples[0].z, &samples[0].output.signals);
            let groups = law.groups();
            for s in &samples {
                let [d2, d5] = law.estimated_det(&s.state.q1, &s.z);
                assert!(
                    d2.min(d5) >= gains.adaptive.det_bound * (1.0 - 1e-9),
                    "{label}: estimated det D {d2}, {d5} below δ at t = {}",
                    s.t
                );
                let mut offset = 0;
                for (i, (&n, gamma)) in groups.iter().zip(gains.adaptive.gamma).enumerate() {
                    let error: f64 = (offset..offset + n).map(|k| (s.z[k] - truth[k]).powi(2)).sum();
                    assert!(
                        0.5 * error / gamma <= v0 * (1.0 + 1e-6),
                        "{label}: θ̂{} leaves its bound at t = {}",
                        i + 1,
                        s.t
                    );
                    offset += n;
                }
            }
        }
    }
}

/// (e) The regressor built from the chain's parameter basis reproduces
/// D(q) a + C(q, q̇) v + g(q) at random states to 1e-12, on arm2 (both planes) and arm3,
/// and the chain rebuilt from its inertial parameters is the same chain.
#[test]
fn the_mechanical_regressor_reproduces_the_dynamics() {
    fn check<const N: usize>(chain: &Chain<N>, label: &str) {
        let base = BaseParameters::new(chain);
        let b = base.of(chain);
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut draw = |r: f64| SVector::<f64, N>::from_fn(|_, _| rng.random_range(-r..=r));
        for _ in 0..20 {
            let (q, dq, v, a) = (draw(3.0), draw(2.0), draw(2.0), draw(5.0));
            let jet = chain.inertia_jet(&q);
            let expected = jet.d * a + jet.coriolis(&dq) * v + jet.g;
            let got: SVector<f64, N> = base
                .columns(chain, &q)
                .iter()
                .zip(&b)
                .map(|(c, bk)| (c.d * a + c.coriolis(&dq) * v + c.g) * *bk)
                .sum();
            let error = (got - expected).amax();
            assert!(error < 1e-12 * expected.amax().max(1.0), "{label}: Y b − (D a + C v + g) = {error:e}");
        }
        let rebuilt = chain.with_inertial_parameters(&chain.inertial_parameters()).unwrap();
        for (a, b) in rebuilt.links.iter().zip(&chain.links) {
            assert!((a.mass - b.mass).abs() < 1e-15 && (a.com - b.com).amax() < 1e-15);
            assert!((a.inertia - b.inertia).amax() < 1e-15, "{label}: rebuilt inertia");
        }
        eprintln!("{label}: {} base parameters", base.len());
    }
    check(&arm2(&SETS[0], Plane::Horizontal).0.chain, "arm2 horizontal");
    check(&arm2(&SETS[0], Plane::Vertical).0.chain, "arm2 vertical");
    check(&arm3(Plane::Vertical).0.chain, "arm3");
}

/// The law builds on the 3-DOF chain, and its V_BBa with the true parameters follows the
/// stated derivative over a short run from estimates off by +50 %.
#[test]
fn the_3_dof_law_satisfies_its_lyapunov_identity() {
    let (plant, gains) = arm3(Plane::Vertical);
    let mut scenario = continuous(&plant, &gains, ControllerKind::AdaptiveBackstepping, 0.2, 50.0);
    scenario.model = plant.with_link_scale(1.5);
    let law = AdaptiveBackstepping::new(&scenario.model, &gains);
    eprintln!("arm3: estimates per group {:?}, total {}", law.groups(), law.state_len());
    let samples = trajectory(&scenario);
    let v = |s: &Kept<3>| law.lyapunov(&plant.chain, &s.state, &s.z, &s.output.signals);
    let v0 = v(&samples[0]);
    for s in &samples {
        let residual = (v(s) - v0 - s.lyapunov_integral.unwrap()).abs() / v0;
        assert!(residual < 1e-7, "t = {}: V_BBa residual {residual:e}", s.t);
    }
}

#[test]
fn probe_convergence() {
    let gamma: Vec<f64> = std::env::var("GAMMA").unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    let set: usize = std::env::var("SET").unwrap().parse().unwrap();
    let scale: f64 = std::env::var("SCALE").unwrap().parse().unwrap();
    let (plant, mut gains) = arm2(&SETS[set], Plane::Horizontal);
    gains.adaptive.gamma = gamma.try_into().unwrap();
    let t0 = std::time::Instant::now();
    let (law, samples) = run(&plant, &gains, scale, 20.0, 20.0);
    let min_det = samples.iter().map(|s| { let [a, b] = law.estimated_det(&s.state.q1, &s.z); a.min(b) }).fold(f64::INFINITY, f64::min);
    for s in samples.iter().step_by(40) {
        eprintln!("t {:.1} |q1e| {:.3e}", s.t, s.output.signals.q1_error.norm());
    }
    eprintln!("RESULT gamma {:?} set {set} scale {scale}: settle {} min det {min_det:.3} wall {:?} max|u| {}", gains.adaptive.gamma, settling_time(&samples, 1e-3), t0.elapsed(), samples.iter().map(|s| s.output.u.amax()).fold(0.0, f64::max));
}
