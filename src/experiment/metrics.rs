//! The measures the paper compares (Sections 4 and 5), accumulated from the sample
//! stream in constant memory.

use nalgebra::SVector;
use serde::Serialize;

use super::record::{RecordError, Recorder, Sample};

/// Tracking and effort measures of one run on its control grid.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// Number of samples.
    pub samples: usize,
    /// Time of the last sample, s.
    pub end_time: f64,
    /// RMS over time of |q̃1| (Euclidean over joints), rad.
    pub rms_error: f64,
    /// |q̃1| at the last sample, rad.
    pub final_error: f64,
    /// max over time of |q̃1|, rad.
    pub max_error: f64,
    /// max over time and joints of |u_i|, N·m.
    pub peak_torque: f64,
    /// RMS over time of |u|, N·m.
    pub rms_torque: f64,
    /// Σ_k Σ_i |u_i(t_k) − u_i(t_k−1)|, N·m: total variation on the control grid.
    pub torque_variation: f64,
    /// The total variation per joint, N·m.
    pub torque_variation_per_joint: Vec<f64>,
    /// max over time of |u_i| per joint, N·m.
    pub peak_torque_per_joint: Vec<f64>,
    /// max_t |V(t) − V(0) − ∫₀ᵗ V̇_formula| / max(V(0), 1e-12): how well the stated
    /// Lyapunov derivative holds (continuous mode only).
    pub lyapunov_residual: Option<f64>,
}

/// Accumulates [`Metrics`] from one engine's samples.
#[derive(Clone, Debug)]
pub struct MetricsRecorder<const N: usize> {
    samples: usize,
    end_time: f64,
    sum_error2: f64,
    final_error: f64,
    max_error: f64,
    sum_torque2: f64,
    peak: SVector<f64, N>,
    variation: SVector<f64, N>,
    last_u: Option<SVector<f64, N>>,
    lyapunov_start: Option<f64>,
    lyapunov_residual: Option<f64>,
}

impl<const N: usize> Default for MetricsRecorder<N> {
    fn default() -> Self {
        MetricsRecorder {
            samples: 0,
            end_time: 0.0,
            sum_error2: 0.0,
            final_error: 0.0,
            max_error: 0.0,
            sum_torque2: 0.0,
            peak: SVector::zeros(),
            variation: SVector::zeros(),
            last_u: None,
            lyapunov_start: None,
            lyapunov_residual: None,
        }
    }
}

impl<const N: usize> MetricsRecorder<N> {
    /// The measures so far.
    pub fn metrics(&self) -> Metrics {
        let n = self.samples.max(1) as f64;
        Metrics {
            samples: self.samples,
            end_time: self.end_time,
            rms_error: (self.sum_error2 / n).sqrt(),
            final_error: self.final_error,
            max_error: self.max_error,
            peak_torque: self.peak.max(),
            rms_torque: (self.sum_torque2 / n).sqrt(),
            torque_variation: self.variation.sum(),
            torque_variation_per_joint: self.variation.iter().copied().collect(),
            peak_torque_per_joint: self.peak.iter().copied().collect(),
            lyapunov_residual: self.lyapunov_residual,
        }
    }
}

impl<const N: usize> Recorder<N> for MetricsRecorder<N> {
    fn record(&mut self, s: &Sample<N>) -> Result<(), RecordError> {
        let error = s.tracking_error().norm();
        let u = s.output.u;
        self.samples += 1;
        self.end_time = s.t;
        self.sum_error2 += error * error;
        self.final_error = error;
        self.max_error = self.max_error.max(error);
        self.sum_torque2 += u.norm_squared();
        self.peak = self.peak.zip_map(&u, |p, v| p.max(v.abs()));
        if let Some(last) = self.last_u {
            self.variation += (u - last).abs();
        }
        self.last_u = Some(u);
        if let Some(w) = s.lyapunov_integral {
            let v = s.output.signals.lyapunov;
            let v0 = *self.lyapunov_start.get_or_insert(v);
            let residual = (v - v0 - w).abs() / v0.abs().max(1e-12);
            self.lyapunov_residual = Some(self.lyapunov_residual.unwrap_or(0.0).max(residual));
        }
        Ok(())
    }
}
