//! A campaign: the cross product of controllers and stiffness sets for one robot and
//! one set of options, run in parallel (rayon), each run independent and deterministic,
//! results in a fixed order whatever the thread count.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::record::{Tee, Trace};
use super::{
    ForDof, Limits, Mode, Outcome, RecordError, Recorder, Scenario, Stop, Timing, dispatch, run,
};
use crate::control::{ControllerKind, Gains};
use crate::effects::Effect;
use crate::log::csv::CsvRecorder;
use crate::log::mcap::{McapLog, Provenance, RunInfo, RunLog};
use crate::log::scene::Scene;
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

/// Which simulators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Engines {
    /// The analytic Spong model (the rigid model for the rigid baseline).
    Analytic,
    /// MuJoCo, with the analytic Spong model alongside in lockstep; MuJoCo rows only.
    Mujoco,
    /// MuJoCo and the analytic model in lockstep; rows of both.
    Both,
}

/// A validated request for a set of runs.
#[derive(Clone, Debug)]
pub struct Request {
    /// The robot.
    pub description: Description,
    /// The simulators.
    pub engines: Engines,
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
    /// Unmodelled effects.
    pub effects: Vec<Effect>,
    /// Seed of the measurement noise.
    pub seed: u64,
    /// Relative error of the controllers' link parameters: their model has every link's
    /// mass and inertia times 1 + this (the plant keeps the true ones). 0 = exact.
    pub parameter_error: f64,
    /// Where to write the time series of each run as CSV (one controller only).
    pub csv: Option<PathBuf>,
    /// Where to write the MCAP recording of the campaign.
    pub mcap: Option<PathBuf>,
    /// Keep each run's samples in its row ([`Row::trace`]), for figures.
    pub traces: bool,
    /// A request to stop early (signals), shared by the runs.
    pub stop: Stop,
    /// What the recording's `flexjoint` metadata says about the command (its line,
    /// options); the options of the request are added to it.
    pub provenance: BTreeMap<String, String>,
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
    /// MuJoCo could not be set up.
    #[cfg(feature = "mujoco")]
    #[error(transparent)]
    Mujoco(#[from] crate::engine::mujoco::MujocoError),
    /// Options that do not go together.
    #[error("{0}")]
    Options(String),
}

/// One run of a campaign: which law at which stiffness.
#[derive(Clone, Debug)]
struct RunSpec {
    controller: ControllerKind,
    stiffness: StiffnessSet,
    /// Position in the request's order.
    order: usize,
}

impl Request {
    /// Checks that the options go together.
    pub fn check(&self) -> Result<(), CampaignError> {
        let options = |m: String| Err(CampaignError::Options(m));
        if self.engines != Engines::Analytic {
            if !cfg!(feature = "mujoco") {
                return options("this flexjoint was built without MuJoCo (--no-default-features): use --engine analytic".into());
            }
            if self.timing.mode == Mode::Continuous {
                return options(
                    "--engine mujoco and both step MuJoCo at the control rate: use --mode sampled"
                        .into(),
                );
            }
        } else if let Some(e) = self.effects.iter().find(|e| e.acts_on_model()) {
            return options(format!(
                "effect '{}' changes the MuJoCo model: use --engine mujoco or both",
                e.name()
            ));
        }
        if self.timing.mode == Mode::Continuous && !self.effects.is_empty() {
            return options(format!(
                "effect '{}' acts in the sampled loop: use --mode sampled",
                self.effects[0].name()
            ));
        }
        Ok(())
    }

    fn specs(&self) -> Vec<RunSpec> {
        self.stiffness_sets
            .iter()
            .flat_map(|s| self.controllers.iter().map(move |&c| (c, s)))
            .enumerate()
            .map(|(order, (controller, s))| RunSpec {
                controller,
                stiffness: s.clone(),
                order,
            })
            .collect()
    }

    /// The scenario of `controller` at `stiffness` with `N` joints, as this request runs
    /// it: arm.md's start, the request's reference, timing, effects and parameter error.
    pub fn scenario<const N: usize>(
        &self,
        controller: ControllerKind,
        stiffness: &StiffnessSet,
    ) -> Result<Scenario<N>, ModelError> {
        let plant = self
            .description
            .robot::<N>(self.plane, &stiffness.stiffness)?;
        let gains = Gains::new(&plant, &self.description.gains)?;
        let reference = match self.reference {
            ReferenceKind::Sinusoid => Reference::paper(),
            ReferenceKind::RestToRest => Reference::rest_to_rest(self.duration / 2.0),
        };
        Ok(Scenario {
            start: Scenario::paper_start(&plant, &reference),
            model: plant.with_link_scale(1.0 + self.parameter_error),
            plant,
            gains,
            reference,
            controller,
            duration: self.duration,
            timing: self.timing,
            limits: Limits::default(),
            effects: self.effects.clone(),
            seed: self.seed,
            stop: self.stop.clone(),
        })
    }

    /// The engine names whose streams are written (CSV) for this request.
    fn streams(&self, controller: ControllerKind) -> Vec<&'static str> {
        match self.engines {
            Engines::Analytic if controller.is_rigid() => vec!["rigid"],
            Engines::Analytic => vec!["analytic"],
            Engines::Mujoco => vec!["mujoco"],
            Engines::Both => vec!["analytic", "mujoco"],
        }
    }

    /// The `flexjoint` metadata of the recording.
    fn provenance(&self) -> Provenance {
        let mut entries = self.provenance.clone();
        let t = &self.timing;
        let list = |items: Vec<String>| items.join(" ");
        let options = [
            ("engines", format!("{:?}", self.engines).to_lowercase()),
            ("plane", self.plane.name().into()),
            ("reference", format!("{:?}", self.reference)),
            ("mode", t.mode.name().into()),
            ("rate_hz", t.rate.to_string()),
            ("dt_s", t.dt().to_string()),
            (
                "integrator",
                format!(
                    "{:?} rtol={} atol={}",
                    t.integrator.method, t.integrator.rtol, t.integrator.atol
                )
                .to_lowercase(),
            ),
            ("duration_s", self.duration.to_string()),
            ("seed", self.seed.to_string()),
            ("parameter_error", self.parameter_error.to_string()),
            (
                "effects",
                list(self.effects.iter().map(Effect::label).collect()),
            ),
            (
                "controllers",
                list(
                    self.controllers
                        .iter()
                        .map(|c| c.name().to_string())
                        .collect(),
                ),
            ),
            (
                "stiffness_sets",
                list(
                    self.stiffness_sets
                        .iter()
                        .map(|s| format!("{}={:?}", s.name, s.stiffness))
                        .collect(),
                ),
            ),
        ];
        entries.extend(options.into_iter().map(|(k, v)| (k.to_string(), v)));
        Provenance { entries }
    }

    /// How one run appears in the recording.
    fn run_info<const N: usize>(&self, spec: &RunSpec, scenario: &Scenario<N>) -> RunInfo {
        let mut metadata = scenario.gains.describe();
        metadata.insert("controller".into(), spec.controller.name().into());
        metadata.insert("equation".into(), spec.controller.equation().into());
        metadata.insert("stiffness_set".into(), spec.stiffness.name.clone());
        metadata.insert(
            "stiffness".into(),
            format!("{:?}", spec.stiffness.stiffness),
        );
        let on = if self.engines == Engines::Analytic {
            "analytic"
        } else {
            "mujoco"
        };
        RunInfo {
            name: format!(
                "{}/{}",
                topic_safe(spec.controller.name()),
                topic_safe(&spec.stiffness.name)
            ),
            metadata,
            effects: (on.into(), self.effects.iter().map(Effect::label).collect()),
            noise: self
                .effects
                .iter()
                .any(|e| matches!(e, Effect::Noise(s) if *s > 0.0)),
            plane: self.plane,
            order: spec.order,
        }
    }

    /// Runs one scenario, feeding `recorder`, and returns its rows.
    fn run_one<const N: usize>(
        &self,
        spec: &RunSpec,
        scenario: &Scenario<N>,
        recorder: &mut dyn Recorder<N>,
    ) -> Result<Vec<Row>, CampaignError> {
        let row = |outcome: Outcome| {
            Row::new(
                spec.controller,
                &spec.stiffness,
                self.plane,
                &self.timing,
                self.duration,
                outcome,
            )
        };
        match self.engines {
            Engines::Analytic => Ok(vec![row(run(scenario, recorder)?)]),
            #[cfg(feature = "mujoco")]
            Engines::Mujoco | Engines::Both => {
                use crate::engine::mujoco::{MujocoEngine, Setup};
                use crate::robot::mjcf::{self, Variant};
                let variant = if self.effects.contains(&Effect::Coupling) {
                    Variant::Complete
                } else {
                    Variant::Spong
                };
                let path = mjcf::path(&self.description, variant);
                let joints = self.description.joint_names();
                let setup = Setup {
                    path: &path,
                    joints: &joints,
                    plane: self.plane,
                    stiffness: &spec.stiffness.stiffness,
                    dt: self.timing.dt(),
                    effects: &self.effects,
                };
                let mut mujoco = MujocoEngine::<N>::new(&setup, &scenario.start)?;
                let mut analytic = scenario.spong_engine();
                let (a, m, differences) =
                    super::run_lockstep(scenario, &mut analytic, &mut mujoco, recorder)?;
                let m = row(m).with_differences(differences);
                Ok(if self.engines == Engines::Both {
                    vec![row(a), m]
                } else {
                    vec![m]
                })
            }
            #[cfg(not(feature = "mujoco"))]
            Engines::Mujoco | Engines::Both => {
                unreachable!("Request::check rejects MuJoCo without the feature")
            }
        }
    }
}

struct Execute<'a>(&'a Request);

impl ForDof for Execute<'_> {
    type Output = Result<Vec<Row>, CampaignError>;

    fn call<const N: usize>(self) -> Self::Output {
        let request = self.0;
        let specs = request.specs();
        // A law that does not fit the robot says so before any file is opened.
        for spec in &specs {
            let scenario = request.scenario::<N>(spec.controller, &spec.stiffness)?;
            spec.controller
                .fits(&scenario.model, &scenario.gains)
                .map_err(|e| CampaignError::Options(format!("{}: {e}", spec.controller.name())))?;
        }
        let log = match &request.mcap {
            Some(path) => Some(McapLog::create(
                path,
                &request.description,
                &request.provenance(),
            )?),
            None => None,
        };
        let scene = Scene::new(&request.description);
        let run = |spec: &RunSpec| -> Result<Vec<Row>, CampaignError> {
            if request.stop.requested().is_some() {
                // Stopped before this run began: nothing to report.
                return Ok(Vec::new());
            }
            let scenario = request.scenario::<N>(spec.controller, &spec.stiffness)?;
            let streams = request.streams(spec.controller);
            let mut csv = match &request.csv {
                Some(path) => streams
                    .iter()
                    .map(|&engine| {
                        CsvRecorder::create(
                            &csv_path(
                                path,
                                specs.len() > 1,
                                &spec.stiffness,
                                streams.len() > 1,
                                engine,
                            ),
                            engine,
                        )
                    })
                    .collect::<Result<Vec<_>, _>>()?,
                None => Vec::new(),
            };
            let mut mcap = match &log {
                Some(log) => Some(RunLog::new(log, &scene, request.run_info(spec, &scenario))?),
                None => None,
            };
            let mut traces: Vec<Trace> = match request.traces {
                true => streams.iter().map(|&engine| Trace::new(engine)).collect(),
                false => Vec::new(),
            };
            let mut recorders: Vec<&mut dyn Recorder<N>> =
                csv.iter_mut().map(|c| c as &mut dyn Recorder<N>).collect();
            recorders.extend(traces.iter_mut().map(|t| t as &mut dyn Recorder<N>));
            if let Some(m) = mcap.as_mut() {
                recorders.push(m);
            }
            let rows = request.run_one::<N>(spec, &scenario, &mut Tee(recorders));
            csv.into_iter().try_for_each(CsvRecorder::finish)?;
            let rows: Vec<Row> = rows?
                .into_iter()
                .map(|row| {
                    let trace = traces.iter().position(|t| t.engine == row.engine);
                    Row {
                        trace: trace.map(|i| traces.swap_remove(i)),
                        ..row
                    }
                })
                .collect();
            if let Some(m) = mcap {
                m.finish(&rows)?;
            }
            Ok(rows)
        };
        let rows: Result<Vec<Vec<Row>>, CampaignError> = specs.par_iter().map(run).collect();
        // Close the recording whatever happened, so that it is readable up to the failure.
        let closed = log.as_ref().map_or(Ok(()), McapLog::finish);
        let rows = rows?;
        closed?;
        Ok(rows.into_iter().flatten().collect())
    }
}

/// A name as it can appear unquoted in a Foxglove message path: letters, digits and
/// `_` (so `backstepping-robust` becomes `backstepping_robust`, `1,4` becomes `1_4`).
pub fn topic_safe(name: &str) -> String {
    name.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}

/// The CSV file of one stream: `path` itself if it is the only one, else `path` with the
/// stiffness set's name (several sets) and the engine's (two engines) before the extension.
fn csv_path(
    path: &Path,
    several_sets: bool,
    set: &StiffnessSet,
    several_streams: bool,
    engine: &str,
) -> PathBuf {
    let mut labels = Vec::new();
    if several_sets {
        labels.push(set.name.replace(',', "_"));
    }
    if several_streams {
        labels.push(engine.to_string());
    }
    if labels.is_empty() {
        return path.to_path_buf();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let extension = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    path.with_file_name(format!("{stem}-{}{extension}", labels.join("-")))
}

/// Runs every (stiffness set, controller) pair of the request.
pub fn execute(request: &Request) -> Result<Vec<Row>, CampaignError> {
    request.check()?;
    dispatch(request.description.dof(), Execute(request))
}
