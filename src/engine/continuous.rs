//! The closed loop in continuous time: plant, controller state and the integral of the
//! law's stated Lyapunov derivative integrated together by an adaptive method of the
//! `differential-equations` crate, the controller evaluated inside the right-hand side.
//!
//! The integrated vector is y = (q1, q̇1, q2, q̇2, z, W) with z the controller's
//! internal state and W = ∫ V̇_formula dt, so that V(t) − V(0) − W(t) measures how well
//! the stated derivative holds along the trajectory (zero up to integration accuracy on
//! the nominal model).
//!
//! Two methods: Dormand–Prince 8(5,3) (explicit, 7th-order dense output) for most runs,
//! and Radau IIA of order 5 (implicit, L-stable) for the stiff loops of large
//! stiffnesses, where an explicit method's step is bounded by the fastest mode even once
//! that mode has decayed. The crate's Radau handles fixed-size states only (its resets
//! use `Y::zeros()`, empty for a `Vec`), so y is then padded into an array of a
//! capacity [`RADAU_CAPACITY`]; the padding stays zero and its Jacobian columns are not
//! computed.

use differential_equations::control::ControlFlag;
use differential_equations::interpolate::Interpolation;
use differential_equations::linalg::Matrix;
use differential_equations::ode::{ODE, OrdinaryNumericalMethod, solve_ode};
use differential_equations::prelude::{ExplicitRungeKutta, ImplicitRungeKutta};
use differential_equations::solout::Solout;
use differential_equations::solution::Solution;
use differential_equations::traits::State as OdeState;

use crate::control::Controller;
use crate::reference::Reference;
use crate::robot::{Plant, State};

/// The adaptive method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Dormand–Prince 8(5,3), explicit: the default.
    Dop853,
    /// Radau IIA of order 5, implicit: for stiff loops (large K).
    Radau5,
}

/// The largest y (4n + controller state + 1) the Radau method takes.
pub const RADAU_CAPACITY: usize = 32;

/// Settings of the adaptive integration.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Integrator {
    /// The method. Default Dormand–Prince 8(5,3).
    pub method: Method,
    /// Relative tolerance. Default 1e-9.
    pub rtol: f64,
    /// Absolute tolerance. Default 1e-11.
    pub atol: f64,
    /// Most steps before giving up. Default 10⁷.
    pub max_steps: usize,
    /// Largest step, s. Default ∞.
    pub h_max: f64,
}

impl Default for Integrator {
    fn default() -> Integrator {
        Integrator {
            method: Method::Dop853,
            rtol: 1e-9,
            atol: 1e-11,
            max_steps: 10_000_000,
            h_max: f64::INFINITY,
        }
    }
}

/// How an integration ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Ending {
    /// It reached the final time.
    Completed,
    /// The sample callback asked to stop (divergence found).
    Stopped,
    /// A stop request (a signal) ended it between two steps, at time `time`, s.
    Interrupted {
        /// Simulation time of the last step taken, s.
        time: f64,
    },
    /// It used up its step budget [`Integrator::max_steps`] at time `time`, s: the run is
    /// unfinished, not diverged.
    Budget {
        /// Simulation time reached, s.
        time: f64,
    },
    /// The method failed (step size underflow, too many steps, …) at time `time`.
    Failed {
        /// Simulation time of the failure, s.
        time: f64,
        /// What the method reported.
        message: String,
    },
}

/// ẏ of the closed loop, over the first `len` entries of any state container.
struct ClosedLoop<'a, const N: usize> {
    plant: &'a dyn Plant<N>,
    controller: &'a dyn Controller<N>,
    reference: &'a Reference<N>,
    len: usize,
}

impl<const N: usize> ClosedLoop<'_, N> {
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        let x = State::<N>::read_from(y);
        let nz = self.controller.state_len();
        let z = &y[4 * N..4 * N + nz];
        let (x_dot, rest) = dy.split_at_mut(4 * N);
        let (z_dot, w_dot) = rest.split_at_mut(nz);
        let out = self
            .controller
            .control(&self.reference.jet(t), &x, z, z_dot);
        self.plant.derivative(&x, &out.u).write_to(x_dot);
        w_dot[0] = out.signals.lyapunov_rate;
    }
}

impl<const N: usize, Y> ODE<f64, Y> for ClosedLoop<'_, N>
where
    Y: OdeState<f64> + AsRef<[f64]> + AsMut<[f64]>,
{
    fn diff(&self, t: f64, y: &Y, dy: &mut Y) {
        self.rhs(t, &y.as_ref()[..self.len], &mut dy.as_mut()[..self.len]);
    }

    /// Forward differences over the entries in use; the padding has a zero Jacobian.
    fn jacobian(&self, t: f64, y: &Y, j: &mut Matrix<f64>) {
        let y = &y.as_ref()[..self.len];
        let mut f0 = vec![0.0; self.len];
        let mut f1 = vec![0.0; self.len];
        let mut perturbed = y.to_vec();
        self.rhs(t, y, &mut f0);
        for col in 0..self.len {
            let h = f64::EPSILON.sqrt() * y[col].abs().max(1.0);
            perturbed[col] = y[col] + h;
            self.rhs(t, &perturbed, &mut f1);
            perturbed[col] = y[col];
            for row in 0..self.len {
                j[(row, col)] = (f1[row] - f0[row]) / h;
            }
        }
    }
}

/// Emits the solution on a uniform grid t_k = k·period, k = 0..=steps.
struct Grid<'a> {
    period: f64,
    steps: usize,
    next: usize,
    len: usize,
    on_sample: &'a mut dyn FnMut(f64, &[f64]) -> bool,
    /// Asked after every step: a stop request ends the integration there.
    stopped: &'a dyn Fn() -> bool,
    /// Where a stop request ended it.
    interrupted: Option<f64>,
}

impl<Y> Solout<f64, Y> for Grid<'_>
where
    Y: OdeState<f64> + AsRef<[f64]>,
{
    fn solout<I>(
        &mut self,
        t_curr: f64,
        _t_prev: f64,
        y_curr: &Y,
        _y_prev: &Y,
        interpolator: &mut I,
        _solution: &mut Solution<f64, Y>,
    ) -> ControlFlag<f64, Y>
    where
        I: Interpolation<f64, Y> + ?Sized,
    {
        if (self.stopped)() {
            self.interrupted = Some(t_curr);
            return ControlFlag::Terminate;
        }
        let tolerance = 1e-12 * t_curr.abs().max(1.0);
        while self.next <= self.steps {
            let t = self.next as f64 * self.period;
            if t > t_curr + tolerance {
                break;
            }
            let keep_going = if (t - t_curr).abs() <= tolerance {
                (self.on_sample)(t, &y_curr.as_ref()[..self.len])
            } else {
                match interpolator.interpolate(t) {
                    Ok(y) => (self.on_sample)(t, &y.as_ref()[..self.len]),
                    Err(_) => false,
                }
            };
            self.next += 1;
            if !keep_going {
                return ControlFlag::Terminate;
            }
        }
        ControlFlag::Continue
    }
}

/// Integrates the closed loop from `x0` (controller state `z0`, W = 0) over
/// `steps · period` seconds and hands the state vector y to `on_sample` at every grid
/// time; `on_sample` returns false to stop. `stopped` is asked after every step (a grid
/// period may hold millions of them), and true ends the integration there.
#[allow(clippy::too_many_arguments)]
pub fn integrate<const N: usize>(
    plant: &dyn Plant<N>,
    controller: &dyn Controller<N>,
    reference: &Reference<N>,
    x0: &State<N>,
    z0: &[f64],
    period: f64,
    steps: usize,
    integrator: &Integrator,
    on_sample: &mut dyn FnMut(f64, &[f64]) -> bool,
    stopped: &dyn Fn() -> bool,
) -> Ending {
    let len = 4 * N + z0.len() + 1;
    let mut y0 = vec![0.0; len];
    x0.write_to(&mut y0);
    y0[4 * N..4 * N + z0.len()].copy_from_slice(z0);
    let system = ClosedLoop {
        plant,
        controller,
        reference,
        len,
    };
    let mut grid = Grid {
        period,
        steps,
        next: 0,
        len,
        on_sample,
        stopped,
        interrupted: None,
    };
    let tf = steps as f64 * period;
    let i = integrator;
    let result = match i.method {
        Method::Radau5 if len <= RADAU_CAPACITY => {
            let mut y = [0.0; RADAU_CAPACITY];
            y[..len].copy_from_slice(&y0);
            let mut method = ImplicitRungeKutta::radau5()
                .rtol(i.rtol)
                .atol(i.atol)
                .max_steps(i.max_steps)
                .h_max(i.h_max);
            solve(&mut method, &system, tf, &y, &mut grid)
        }
        // Radau with a larger state would need a larger array: Dormand–Prince instead.
        _ => {
            let mut method = ExplicitRungeKutta::dop853()
                .rtol(i.rtol)
                .atol(i.atol)
                .max_steps(i.max_steps)
                .h_max(i.h_max);
            solve(&mut method, &system, tf, &y0, &mut grid)
        }
    };
    match (result, grid.interrupted) {
        (_, Some(time)) => Ending::Interrupted { time },
        (Ok(()), None) if grid.next > steps => Ending::Completed,
        (Ok(()), None) => Ending::Stopped,
        (Err(Failure::Budget(time)), None) => Ending::Budget { time },
        (Err(Failure::Method { time, message }), None) => Ending::Failed { time, message },
    }
}

fn solve<Y, S, F>(
    method: &mut S,
    system: &F,
    tf: f64,
    y0: &Y,
    grid: &mut Grid,
) -> Result<(), Failure>
where
    Y: OdeState<f64> + AsRef<[f64]>,
    S: OrdinaryNumericalMethod<f64, Y> + Interpolation<f64, Y>,
    F: ODE<f64, Y>,
{
    solve_ode(method, system, 0.0, tf, y0, grid)
        .map(|_| ())
        .map_err(|e| {
            use differential_equations::error::Error as E;
            let (time, message) = match e {
                E::MaxSteps { t, .. } => return Failure::Budget(t),
                E::StepSize { t, .. } => (t, "integrator: step size underflow".into()),
                E::Stiffness { t, .. } => (t, "integrator: stiffness detected".into()),
                E::LinearAlgebra { t, msg, .. } => (t, format!("integrator: {msg}")),
                other => (f64::NAN, format!("integrator: {other:?}")),
            };
            Failure::Method { time, message }
        })
}

/// Why [`solve`] ended early.
enum Failure {
    /// The step budget ran out at this time, s.
    Budget(f64),
    /// The method failed.
    Method { time: f64, message: String },
}

/// The spectral radius of ∂ẏ/∂y of the closed loop at time `t`, state `x` and controller
/// state `z`: the fastest rate the loop has there, 1/s (central differences, eigenvalues
/// of the dense Jacobian). An explicit method's step is bounded by about 3.3 over it.
pub fn spectral_radius<const N: usize>(
    plant: &dyn Plant<N>,
    controller: &dyn Controller<N>,
    reference: &Reference<N>,
    t: f64,
    x: &State<N>,
    z: &[f64],
) -> f64 {
    let len = 4 * N + z.len() + 1;
    let system = ClosedLoop {
        plant,
        controller,
        reference,
        len,
    };
    let mut y = vec![0.0; len];
    x.write_to(&mut y);
    y[4 * N..4 * N + z.len()].copy_from_slice(z);
    let (mut plus, mut minus) = (vec![0.0; len], vec![0.0; len]);
    let mut jacobian = nalgebra::DMatrix::<f64>::zeros(len, len);
    for col in 0..len {
        let h = 1e-6 * y[col].abs().max(1.0);
        let mut shifted = y.clone();
        shifted[col] += h;
        system.rhs(t, &shifted, &mut plus);
        shifted[col] -= 2.0 * h;
        system.rhs(t, &shifted, &mut minus);
        for row in 0..len {
            jacobian[(row, col)] = (plus[row] - minus[row]) / (2.0 * h);
        }
    }
    jacobian
        .complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max)
}
