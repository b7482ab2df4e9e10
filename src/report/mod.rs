//! Results as people read them: one row per run, printed as a table or as JSON.

pub mod campaign;
pub mod figures;
pub mod tables;

use serde::Serialize;

use crate::control::Law;
use crate::experiment::{Differences, Metrics, Outcome, Timing, Trace};
use crate::robot::Plane;
use crate::robot::description::StiffnessSet;

/// The summary of one run (JSON keys are the field names).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// "analytic", "rigid" or "mujoco".
    pub engine: &'static str,
    /// "sampled" or "continuous".
    pub mode: &'static str,
    /// The law's command-line name.
    pub controller: String,
    /// Its equation in the paper.
    pub equation: &'static str,
    /// Name of the stiffness set.
    pub stiffness_set: String,
    /// K_i, N·m/rad.
    pub stiffness: Vec<f64>,
    /// Plane of motion.
    pub plane: &'static str,
    /// Control rate, Hz.
    pub rate: f64,
    /// Requested duration, s.
    pub duration: f64,
    /// RMS |q̃1|, rad.
    pub rms_error: f64,
    /// Final |q̃1|, rad.
    pub final_error: f64,
    /// Peak |u_i|, N·m.
    pub peak_torque: f64,
    /// RMS |u|, N·m.
    pub rms_torque: f64,
    /// Σ|Δu| over the control grid and the joints, N·m.
    pub torque_variation: f64,
    /// "completed" (reached the end within the bounds), "diverged", "failed" (its
    /// controller died, hung or sent bad data: see `failed_cause`), "interrupted" (a
    /// signal stopped it) or "unfinished" (a budget ended it: see `unfinished_cause`).
    pub status: &'static str,
    /// Time of divergence, s, or null.
    pub diverged_at: Option<f64>,
    /// The signal that left its bounds, or null.
    pub diverged_signal: Option<String>,
    /// Simulation time at which a signal stopped the run, s, or null.
    pub interrupted_at: Option<f64>,
    /// Simulation time at which a budget ended the run, s, or null.
    pub unfinished_at: Option<f64>,
    /// The budget that ended it ("step budget: 2000 integrator steps used up"), or null.
    pub unfinished_cause: Option<String>,
    /// Simulation time of the control period at which the controller failed, s, or null.
    pub failed_at: Option<f64>,
    /// What the controller did ("the controller exited (exit status: 1) at t = 0.5 s"),
    /// or null.
    pub failed_cause: Option<String>,
    /// max over the run of |x_mujoco − x_analytic|∞ (MuJoCo rows of lockstep runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_state_difference: Option<f64>,
    /// max over the run of |u_mujoco − u_analytic|∞, N·m (MuJoCo rows of lockstep runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_torque_difference: Option<f64>,
    /// max over the run of |q̃1_mujoco − q̃1_analytic|∞, rad (MuJoCo rows of lockstep runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_tracking_difference: Option<f64>,
    /// All measures.
    pub metrics: Metrics,
    /// The run's samples, when the campaign was asked to keep them (not in JSON).
    #[serde(skip)]
    pub trace: Option<Trace>,
}

impl Row {
    /// The row of one run.
    pub fn new(
        controller: impl Into<Law>,
        stiffness: &StiffnessSet,
        plane: Plane,
        timing: &Timing,
        duration: f64,
        outcome: Outcome,
    ) -> Row {
        let m = outcome.metrics;
        let controller = controller.into();
        Row {
            engine: outcome.engine,
            mode: timing.mode.name(),
            controller: controller.name().to_string(),
            equation: controller.equation(),
            stiffness_set: stiffness.name.clone(),
            stiffness: stiffness.stiffness.clone(),
            plane: plane.name(),
            rate: timing.rate,
            duration,
            rms_error: m.rms_error,
            final_error: m.final_error,
            peak_torque: m.peak_torque,
            rms_torque: m.rms_torque,
            torque_variation: m.torque_variation,
            status: match (
                &outcome.divergence,
                &outcome.failed,
                outcome.interrupted,
                &outcome.unfinished,
            ) {
                (Some(_), _, _, _) => "diverged",
                (None, Some(_), _, _) => "failed",
                (None, None, Some(_), _) => "interrupted",
                (None, None, None, Some(_)) => "unfinished",
                (None, None, None, None) => "completed",
            },
            failed_at: outcome.failed.as_ref().map(|f| f.time),
            failed_cause: outcome.failed.map(|f| f.cause),
            interrupted_at: outcome.interrupted,
            unfinished_at: outcome.unfinished.as_ref().map(|u| u.time),
            unfinished_cause: outcome.unfinished.map(|u| u.cause),
            diverged_at: outcome.divergence.as_ref().map(|d| d.time),
            diverged_signal: outcome.divergence.map(|d| d.signal),
            max_state_difference: None,
            max_torque_difference: None,
            max_tracking_difference: None,
            metrics: m,
            trace: None,
        }
    }

    /// The row with the engine differences of a lockstep run.
    pub fn with_differences(self, d: Differences) -> Row {
        Row {
            max_state_difference: Some(d.max_state_difference),
            max_torque_difference: Some(d.max_torque_difference),
            max_tracking_difference: Some(d.max_tracking_difference),
            ..self
        }
    }

    /// Whether the run left its bounds.
    pub fn diverged(&self) -> bool {
        self.diverged_at.is_some()
    }

    /// Whether its controller failed (see `failed_cause`).
    pub fn failed(&self) -> bool {
        self.failed_at.is_some()
    }

    /// Whether the run reached its end within the bounds.
    pub fn completed(&self) -> bool {
        self.status == "completed"
    }

    /// The status with its time and cause: "diverged at 0.0123 s (u_1)", "failed at
    /// 0.5 s (the controller exited …)", "interrupted
    /// at 2.5 s", "unfinished at 0.4 s (step budget: …)" or "completed".
    pub fn describe_status(&self) -> String {
        match (
            &self.diverged_at,
            &self.diverged_signal,
            self.interrupted_at,
            &self.unfinished_at,
            &self.unfinished_cause,
        ) {
            (Some(t), Some(signal), _, _, _) => format!("diverged at {} s ({signal})", number(*t)),
            _ if self.failed_at.is_some() => format!(
                "failed at {} s ({})",
                number(self.failed_at.unwrap_or_default()),
                self.failed_cause.as_deref().unwrap_or_default()
            ),
            (_, _, Some(t), _, _) => format!("interrupted at {} s", number(t)),
            (_, _, _, Some(t), Some(cause)) => format!("unfinished at {} s ({cause})", number(*t)),
            _ => "completed".to_string(),
        }
    }
}

/// A number in a message: as Rust writes it (shortest form that reads back exactly)
/// between 1e-4 and 1e15, in exponent notation outside, so that 1e308 is not 309 digits.
pub fn number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&v.abs()) {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

/// A measure in the summary table: 4 decimals between 1e-3 and 1e6 (and 0), 4
/// significant digits in exponent notation outside.
fn measure(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-3..1e6).contains(&v.abs()) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}

/// A plain-text table of rows, one line per run.
pub fn table(rows: &[Row]) -> String {
    let header = [
        "engine",
        "mode",
        "controller",
        "eq",
        "K",
        "rms |q̃1|",
        "final |q̃1|",
        "peak |u|",
        "rms |u|",
        "Σ|Δu|",
        "max |Δx|",
        "status",
    ];
    let mut lines: Vec<Vec<String>> = vec![header.iter().map(|s| s.to_string()).collect()];
    for r in rows {
        let status = r.describe_status();
        lines.push(vec![
            r.engine.to_string(),
            r.mode.to_string(),
            r.controller.to_string(),
            r.equation.to_string(),
            r.stiffness_set.clone(),
            format!("{:.3e}", r.rms_error),
            format!("{:.3e}", r.final_error),
            measure(r.peak_torque),
            measure(r.rms_torque),
            measure(r.torque_variation),
            r.max_state_difference
                .map_or(String::new(), |d| format!("{d:.3e}")),
            status,
        ]);
    }
    let widths: Vec<usize> = (0..header.len())
        .map(|c| {
            lines
                .iter()
                .map(|l| l[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    for (i, line) in lines.iter().enumerate() {
        let cells: Vec<String> = line
            .iter()
            .zip(&widths)
            .map(|(cell, w)| format!("{cell:<w$}"))
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
        if i == 0 {
            out.push_str(
                &widths
                    .iter()
                    .map(|w| "-".repeat(*w))
                    .collect::<Vec<_>>()
                    .join("  "),
            );
            out.push('\n');
        }
    }
    out
}
