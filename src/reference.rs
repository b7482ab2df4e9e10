//! Desired link trajectories q1d(t): C⁴ functions with exact derivatives up to order 4,
//! which every controller of the paper needs (u̇_R and ü_R contain q1d⁽³⁾ and q1d⁽⁴⁾).

use nalgebra::SVector;

use crate::scalar::time_jet;
use num_dual::Dual2_64;

/// q1d and its first four time derivatives at one instant: `d[k]` = q1d⁽ᵏ⁾ (rad/sᵏ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet<const N: usize> {
    /// Derivatives of order 0 to 4.
    pub d: [SVector<f64, N>; 5],
}

impl<const N: usize> Jet<N> {
    /// q1d.
    pub fn position(&self) -> &SVector<f64, N> {
        &self.d[0]
    }

    /// q̇1d.
    pub fn velocity(&self) -> &SVector<f64, N> {
        &self.d[1]
    }

    /// q̈1d.
    pub fn acceleration(&self) -> &SVector<f64, N> {
        &self.d[2]
    }

    /// The reference derivative of order k as a second-order time jet
    /// (q1d⁽ᵏ⁾, q1d⁽ᵏ⁺¹⁾, q1d⁽ᵏ⁺²⁾), k ≤ 2.
    pub fn time_jet(&self, k: usize) -> SVector<Dual2_64, N> {
        time_jet(&self.d[k], &self.d[k + 1], &self.d[k + 2])
    }
}

/// A desired trajectory of the links.
#[derive(Clone, Debug, PartialEq)]
pub enum Reference<const N: usize> {
    /// q1d,i(t) = c_i + a_i sin(ω_i t): the paper-style trajectory of arm.md (c = 0).
    Sinusoid {
        /// Centres c_i, rad.
        center: SVector<f64, N>,
        /// Amplitudes a_i, rad.
        amplitude: SVector<f64, N>,
        /// Angular frequencies ω_i, rad/s.
        frequency: SVector<f64, N>,
    },
    /// A rest-to-rest move from `start` to `goal` during [t0, t0 + T] whose derivatives
    /// 1 to 4 vanish at both ends (the degree-9 minimum-snap-like polynomial), constant
    /// outside: C⁴ on the whole line.
    RestToRest {
        /// Angles before the move, rad.
        start: SVector<f64, N>,
        /// Angles after the move, rad.
        goal: SVector<f64, N>,
        /// Start time t0, s.
        t0: f64,
        /// Duration T > 0, s.
        duration: f64,
    },
}

/// The shape of the rest-to-rest move: s(τ) = 126τ⁵ − 420τ⁶ + 540τ⁷ − 315τ⁸ + 70τ⁹,
/// the polynomial with s(0) = 0, s(1) = 1 and s⁽ᵏ⁾ = 0 at both ends for k = 1..4.
const REST_TO_REST: [f64; 10] = [0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0];

/// d^k/dτ^k of Σ_j c_j τ^j = Σ_{j ≥ k} c_j j!/(j − k)! τ^(j−k).
fn polynomial_derivative(coefficients: &[f64], k: usize, tau: f64) -> f64 {
    coefficients
        .iter()
        .enumerate()
        .skip(k)
        .map(|(j, &c)| {
            let falling: f64 = (j - k + 1..=j).map(|m| m as f64).product();
            c * falling * tau.powi((j - k) as i32)
        })
        .sum()
}

impl<const N: usize> Reference<N> {
    /// The trajectory of arm.md for an n-joint arm: amplitudes 0.5, 0.4, 0.3, … rad and
    /// frequencies 1, 1.5, 2, … rad/s (for n = 2: q1d = [0.5 sin t, 0.4 sin 1.5t]).
    pub fn paper() -> Reference<N> {
        Reference::Sinusoid {
            center: SVector::zeros(),
            amplitude: SVector::from_fn(|i, _| (0.5 - 0.1 * i as f64).max(0.1)),
            frequency: SVector::from_fn(|i, _| 1.0 + 0.5 * i as f64),
        }
    }

    /// A rest-to-rest move from zero to the paper trajectory's amplitudes in `duration`.
    pub fn rest_to_rest(duration: f64) -> Reference<N> {
        let Reference::Sinusoid { amplitude, .. } = Reference::<N>::paper() else {
            unreachable!()
        };
        Reference::RestToRest {
            start: SVector::zeros(),
            goal: amplitude,
            t0: 0.0,
            duration,
        }
    }

    /// The same trajectory shifted by `offset` (a robot whose zero is outside its joint
    /// limits moves about another centre).
    pub fn about(mut self, offset: &SVector<f64, N>) -> Reference<N> {
        match &mut self {
            Reference::Sinusoid { center, .. } => *center += offset,
            Reference::RestToRest { start, goal, .. } => {
                *start += offset;
                *goal += offset;
            }
        }
        self
    }

    /// Short name for reports.
    pub fn name(&self) -> &'static str {
        match self {
            Reference::Sinusoid { .. } => "sinusoid",
            Reference::RestToRest { .. } => "rest-to-rest",
        }
    }

    /// q1d and its derivatives of order 0..4 at time t.
    pub fn jet(&self, t: f64) -> Jet<N> {
        match self {
            Reference::Sinusoid {
                center,
                amplitude,
                frequency,
            } => Jet {
                d: std::array::from_fn(|k| {
                    SVector::from_fn(|i, _| {
                        let w = frequency[i];
                        // d^k/dt^k sin(ωt) = ω^k sin(ωt + kπ/2)
                        let wave = amplitude[i]
                            * w.powi(k as i32)
                            * (w * t + k as f64 * std::f64::consts::FRAC_PI_2).sin();
                        if k == 0 { center[i] + wave } else { wave }
                    })
                }),
            },
            Reference::RestToRest {
                start,
                goal,
                t0,
                duration,
            } => {
                // Clamping τ is exact: derivatives 1..4 of the shape vanish at both ends.
                let tau = ((t - t0) / duration).clamp(0.0, 1.0);
                Jet {
                    d: std::array::from_fn(|k| {
                        let shape =
                            polynomial_derivative(&REST_TO_REST, k, tau) / duration.powi(k as i32);
                        if k == 0 {
                            start + (goal - start) * shape
                        } else {
                            (goal - start) * shape
                        }
                    }),
                }
            }
        }
    }
}
