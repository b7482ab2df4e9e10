//! The closed loop in continuous time: plant, controller state and the integral of the
//! law's stated Lyapunov derivative integrated together by an adaptive method of the
//! `differential-equations` crate (Dormand–Prince 8(5,3)), the controller evaluated inside
//! the right-hand side.
//!
//! The integrated vector is y = (q1, q̇1, q2, q̇2, z, W) with z the controller's
//! internal state and W = ∫ V̇_formula dt, so that V(t) − V(0) − W(t) measures how well
//! the stated derivative holds along the trajectory (zero up to integration accuracy on
//! the nominal model).

use differential_equations::control::ControlFlag;
use differential_equations::interpolate::Interpolation;
use differential_equations::ode::{ODE, solve_ode};
use differential_equations::prelude::ExplicitRungeKutta;
use differential_equations::solout::Solout;
use differential_equations::solution::Solution;

use crate::control::Controller;
use crate::reference::Reference;
use crate::robot::{Plant, State};

/// Settings of the adaptive integration: Dormand–Prince 8(5,3), explicit, with
/// 7th-order dense output.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Integrator {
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
    /// The method failed (step size underflow, too many steps, …) at time `time`.
    Failed {
        /// Simulation time of the failure, s.
        time: f64,
        /// What the method reported.
        message: String,
    },
}

/// ẏ of the closed loop.
struct ClosedLoop<'a, const N: usize> {
    plant: &'a dyn Plant<N>,
    controller: &'a dyn Controller<N>,
    reference: &'a Reference<N>,
}

impl<const N: usize> ODE<f64, Vec<f64>> for ClosedLoop<'_, N> {
    fn diff(&self, t: f64, y: &Vec<f64>, dy: &mut Vec<f64>) {
        let x = State::<N>::read_from(y);
        let nz = self.controller.state_len();
        let (z, w) = y[4 * N..].split_at(nz);
        debug_assert_eq!(w.len(), 1);
        let (x_dot, rest) = dy.split_at_mut(4 * N);
        let (z_dot, w_dot) = rest.split_at_mut(nz);
        let out = self
            .controller
            .control(&self.reference.jet(t), &x, z, z_dot);
        self.plant.derivative(&x, &out.u).write_to(x_dot);
        w_dot[0] = out.signals.lyapunov_rate;
    }
}

/// Emits the solution on a uniform grid t_k = k·period, k = 0..=steps.
struct Grid<'a> {
    period: f64,
    steps: usize,
    next: usize,
    on_sample: &'a mut dyn FnMut(f64, &[f64]) -> bool,
}

impl Solout<f64, Vec<f64>> for Grid<'_> {
    fn solout<I>(
        &mut self,
        t_curr: f64,
        _t_prev: f64,
        y_curr: &Vec<f64>,
        _y_prev: &Vec<f64>,
        interpolator: &mut I,
        _solution: &mut Solution<f64, Vec<f64>>,
    ) -> ControlFlag<f64, Vec<f64>>
    where
        I: Interpolation<f64, Vec<f64>> + ?Sized,
    {
        let tolerance = 1e-12 * t_curr.abs().max(1.0);
        while self.next <= self.steps {
            let t = self.next as f64 * self.period;
            if t > t_curr + tolerance {
                break;
            }
            let keep_going = if (t - t_curr).abs() <= tolerance {
                (self.on_sample)(t, y_curr)
            } else {
                match interpolator.interpolate(t) {
                    Ok(y) => (self.on_sample)(t, &y),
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
/// time; `on_sample` returns false to stop.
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
) -> Ending {
    let mut y0 = vec![0.0; 4 * N + z0.len() + 1];
    x0.write_to(&mut y0);
    y0[4 * N..4 * N + z0.len()].copy_from_slice(z0);
    let system = ClosedLoop {
        plant,
        controller,
        reference,
    };
    let mut grid = Grid {
        period,
        steps,
        next: 0,
        on_sample,
    };
    let tf = steps as f64 * period;
    let mut method = ExplicitRungeKutta::dop853()
        .rtol(integrator.rtol)
        .atol(integrator.atol)
        .max_steps(integrator.max_steps)
        .h_max(integrator.h_max);
    let result = solve_ode(&mut method, &system, 0.0, tf, &y0, &mut grid).map_err(|e| failure(&e));
    match result {
        Ok(_) if grid.next > steps => Ending::Completed,
        Ok(_) => Ending::Stopped,
        Err((time, message)) => Ending::Failed { time, message },
    }
}

fn failure(error: &differential_equations::error::Error<f64, Vec<f64>>) -> (f64, String) {
    use differential_equations::error::Error as E;
    match error {
        E::MaxSteps { t, .. } => (*t, "integrator: maximum number of steps reached".into()),
        E::StepSize { t, .. } => (*t, "integrator: step size underflow".into()),
        E::Stiffness { t, .. } => (*t, "integrator: stiffness detected".into()),
        E::LinearAlgebra { t, msg, .. } => (*t, format!("integrator: {msg}")),
        other => (f64::NAN, format!("integrator: {other:?}")),
    }
}
