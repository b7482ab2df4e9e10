//! A campaign: the cross product of controllers and stiffness sets for one robot and
//! one set of options, run in parallel (rayon), each run independent and deterministic,
//! results in a fixed order whatever the thread count.

use std::path::PathBuf;

use rayon::prelude::*;

use super::{ForDof, Limits, Outcome, RecordError, Scenario, Timing, dispatch, run};
use crate::control::{ControllerKind, Gains};
use crate::log::csv::CsvRecorder;
use crate::reference::Reference;
use crate::report::Row;
use crate::robot::description::{ModelError, StiffnessSet};
use crate::robot::{Description, Plane};

/// Which desired trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceKind {
    /// arm.md's sinusoid.
    Sinusoid,
    /// A rest-to-rest move over the first half of the run.
    RestToRest,
}

/// A validated request for a set of runs.
#[derive(Clone, Debug)]
pub struct Request {
    /// The robot.
    pub description: Description,
    /// The laws to run.
    pub controllers: Vec<ControllerKind>,
    /// The stiffness sets to run each law at.
    pub stiffness_sets: Vec<StiffnessSet>,
    /// Plane of motion.
    pub plane: Plane,
    /// Desired trajectory.
    pub reference: ReferenceKind,
    /// Simulated time per run, s.
    pub duration: f64,
    /// Rates and integration.
    pub timing: Timing,
    /// Where to write the time series of each run as CSV (one run only).
    pub csv: Option<PathBuf>,
}

/// Why a campaign could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CampaignError {
    /// The model or its gains are invalid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// An output could not be written.
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// One run of a campaign: which law at which stiffness.
#[derive(Clone, Debug)]
struct RunSpec {
    controller: ControllerKind,
    stiffness: StiffnessSet,
}

impl Request {
    fn specs(&self) -> Vec<RunSpec> {
        self.stiffness_sets
            .iter()
            .flat_map(|s| {
                self.controllers.iter().map(|&c| RunSpec {
                    controller: c,
                    stiffness: s.clone(),
                })
            })
            .collect()
    }

    /// Builds the scenario of one run with `N` joints.
    fn scenario<const N: usize>(&self, spec: &RunSpec) -> Result<Scenario<N>, ModelError> {
        let plant = self
            .description
            .robot::<N>(self.plane, &spec.stiffness.stiffness)?;
        let gains = Gains::new(&plant, &self.description.gains)?;
        let reference = match self.reference {
            ReferenceKind::Sinusoid => Reference::paper(),
            ReferenceKind::RestToRest => Reference::rest_to_rest(self.duration / 2.0),
        };
        Ok(Scenario {
            start: Scenario::paper_start(&plant, &reference),
            model: plant.clone(),
            plant,
            gains,
            reference,
            controller: spec.controller,
            duration: self.duration,
            timing: self.timing,
            limits: Limits::default(),
        })
    }

    fn row(&self, spec: &RunSpec, outcome: Outcome) -> Row {
        Row::new(
            spec.controller,
            &spec.stiffness,
            self.plane,
            &self.timing,
            self.duration,
            outcome,
        )
    }
}

struct Execute<'a>(&'a Request);

impl ForDof for Execute<'_> {
    type Output = Result<Vec<Row>, CampaignError>;

    fn call<const N: usize>(self) -> Self::Output {
        let request = self.0;
        let specs = request.specs();
        let scenarios = specs
            .iter()
            .map(|s| request.scenario::<N>(s))
            .collect::<Result<Vec<_>, _>>()?;
        if let Some(path) = &request.csv {
            // One file per run; the request was validated to hold a single controller.
            let paths = csv_paths(path, &specs);
            return specs
                .iter()
                .zip(&scenarios)
                .zip(paths)
                .map(|((spec, scenario), path)| {
                    let mut csv = CsvRecorder::create(&path)?;
                    let outcome = run(scenario, &mut csv)?;
                    csv.finish()?;
                    Ok(request.row(spec, outcome))
                })
                .collect();
        }
        specs
            .par_iter()
            .zip(&scenarios)
            .map(|(spec, scenario)| Ok(request.row(spec, run(scenario, &mut ())?)))
            .collect()
    }
}

/// The CSV file of each run: `path` itself for one run, else `path` with the stiffness
/// set's name before the extension.
fn csv_paths(path: &std::path::Path, specs: &[RunSpec]) -> Vec<PathBuf> {
    if specs.len() == 1 {
        return vec![path.to_path_buf()];
    }
    specs
        .iter()
        .map(|s| {
            let stem = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let extension = path
                .extension()
                .map(|e| format!(".{}", e.to_string_lossy()))
                .unwrap_or_default();
            path.with_file_name(format!(
                "{stem}-{}{extension}",
                s.stiffness.name.replace(',', "_")
            ))
        })
        .collect()
}

/// Runs every (stiffness set, controller) pair of the request.
pub fn execute(request: &Request) -> Result<Vec<Row>, CampaignError> {
    dispatch(request.description.dof(), Execute(request))
}
