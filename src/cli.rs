//! The command line: clap types, and their validation into library requests.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};

use flexjoint::control::ControllerKind;
use flexjoint::effects::Effect;
use flexjoint::engine::continuous::{Integrator, Method};
use flexjoint::experiment::campaign::{self, Engines, ReferenceKind, Request};
use flexjoint::experiment::{Mode, Stop, Timing};
use flexjoint::report;
use flexjoint::robot::mjcf::{self, Variant};
use flexjoint::robot::{Description, Plane};
use flexjoint::study::{self, Setup};

/// Validation harness for flexible-joint robot controllers (Brogliato, Ortega & Lozano 1995).
///
/// Without a subcommand, the options are those of `run`.
#[derive(Debug, Parser)]
#[command(name = "flexjoint", version, args_conflicts_with_subcommands = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run controllers on an engine and print a summary per run.
    Run(RunArgs),
    /// Reproduce Section 5 (Figs 4 and 5, metrics, MCAP), the continuity sweep in K and
    /// the benefit of adaptation (the laws with ±50 % link-parameter errors).
    Paper(PaperArgs),
    /// Noise sensitivity: torque roughness against noise on the measured state.
    Noise(NoiseArgs),
    /// Robustness matrix: every law against every unmodelled effect, on MuJoCo.
    Robustness(RobustnessArgs),
    /// Sampled-data control: the lowest zero-order-hold rate at which each law converges.
    Sampling(SamplingArgs),
    /// Model files derived from a robot description.
    #[command(subcommand)]
    Model(ModelCommand),
}

#[derive(Debug, Clone, Args)]
struct StudyArgs {
    /// Robot description: a TOML file beside its URDF.
    #[arg(long, value_name = "TOML", default_value = "models/arm2.toml")]
    model: PathBuf,
    /// Plane of motion.
    #[arg(long, value_enum, default_value_t = PlaneArg::Horizontal)]
    plane: PlaneArg,
    /// Output folder [default: logs/<study>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

#[derive(Debug, Clone, Args)]
struct PaperArgs {
    #[command(flatten)]
    study: StudyArgs,
    /// Values of k in the continuity sweep K = k·K₀ (0: no sweep).
    #[arg(long, default_value_t = study::continuity::Options::default().points)]
    points: usize,
    /// Largest k of the sweep.
    #[arg(long, default_value_t = study::continuity::Options::default().k_max)]
    k_max: f64,
    /// Integrator steps per run of the sweep; a stiff run's horizon ends where they run out.
    #[arg(long, default_value_t = study::continuity::Options::default().step_budget)]
    step_budget: usize,
    /// Write no MCAP recording.
    #[arg(long)]
    no_mcap: bool,
    /// Also write the golden metrics of the regression tests here.
    #[arg(long, value_name = "PATH", num_args = 0..=1, default_missing_value = "tests/golden/paper-metrics.json")]
    golden: Option<PathBuf>,
}

#[derive(Debug, Clone, Args)]
struct NoiseArgs {
    #[command(flatten)]
    study: StudyArgs,
    /// Noise levels σ on the measured angles, rad (0 = the reference run).
    #[arg(long, value_delimiter = ',', default_value = "0,1e-6,1e-5,1e-4,1e-3")]
    levels: Vec<f64>,
    /// Control rate, Hz.
    #[arg(long, default_value_t = study::noise::Options::default().rate)]
    rate: f64,
    /// Simulated time per run, s.
    #[arg(long, default_value_t = study::noise::Options::default().duration)]
    duration: f64,
    /// Seed of the noise.
    #[arg(long, default_value_t = study::noise::Options::default().seed)]
    seed: u64,
    /// Law(s): all (the baseline and the paper's five laws), or comma-separated names.
    #[arg(long, value_name = "NAME|all", default_value = "all")]
    controller: String,
}

#[derive(Debug, Clone, Args)]
struct RobustnessArgs {
    #[command(flatten)]
    study: StudyArgs,
    /// Effects, one column each: comma-separated NAME[=VALUE] (see `run --effect`), or all
    /// at their default strengths.
    #[arg(long, value_name = "NAME[=VALUE],…|all", default_value = "all")]
    effects: String,
    /// Relative errors of the controllers' link parameters, comma-separated, a column each
    /// (0: no column).
    #[arg(
        long,
        value_name = "E,…",
        value_delimiter = ',',
        default_values_t = study::robustness::Options::default().parameter_errors,
        allow_negative_numbers = true
    )]
    parameter_error: Vec<f64>,
    /// Control rate, Hz.
    #[arg(long, default_value_t = study::robustness::Options::default().rate)]
    rate: f64,
    /// Simulated time per run, s.
    #[arg(long, default_value_t = study::robustness::Options::default().duration)]
    duration: f64,
    /// Law(s): all (the paper's five flexible-joint laws and adaptive-backstepping; the rigid
    /// baseline has no nominal run on the flexible MuJoCo arm), or comma-separated names.
    #[arg(long, value_name = "NAME|all", default_value = "all")]
    controller: String,
}

#[derive(Debug, Clone, Args)]
struct SamplingArgs {
    #[command(flatten)]
    study: StudyArgs,
    /// Lowest rate searched, Hz.
    #[arg(long, default_value_t = study::sampling::Options::default().min_rate)]
    min_rate: f64,
    /// Highest rate searched, Hz.
    #[arg(long, default_value_t = study::sampling::Options::default().max_rate)]
    max_rate: f64,
    /// Bisection steps on log(rate).
    #[arg(long, default_value_t = study::sampling::Options::default().steps)]
    steps: usize,
    /// Simulated time per run, s.
    #[arg(long, default_value_t = study::sampling::Options::default().duration)]
    duration: f64,
    /// Largest final |q̃1| of a converged run, rad.
    #[arg(long, default_value_t = study::sampling::Options::default().tolerance)]
    tolerance: f64,
    /// Law(s): all (the baseline and the paper's five laws), or comma-separated names.
    #[arg(long, value_name = "NAME|all", default_value = "all")]
    controller: String,
}

#[derive(Debug, Subcommand)]
enum ModelCommand {
    /// Write the MuJoCo models (MJCF) of a description beside its TOML: <name>.xml (the
    /// Spong model exactly) and <name>-complete.xml (rotors carried by the links).
    Mjcf(MjcfArgs),
}

#[derive(Debug, Clone, Args)]
struct MjcfArgs {
    /// Robot description: a TOML file beside its URDF.
    #[arg(long, value_name = "TOML", default_value = "models/arm2.toml")]
    model: PathBuf,
    /// Write only this variant.
    #[arg(long, value_enum)]
    variant: Option<VariantArg>,
    /// Print the MJCF of --variant to standard output instead of writing files.
    #[arg(long, requires = "variant")]
    stdout: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum VariantArg {
    /// Rotors on world-fixed hinges: the Spong model exactly.
    Spong,
    /// Rotor i carried by link i − 1 with its mass: the complete model.
    Complete,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum EngineArg {
    /// The analytic Spong model (and the rigid model for slotine-li).
    Analytic,
    /// MuJoCo, with the analytic model alongside in lockstep (MuJoCo rows).
    Mujoco,
    /// MuJoCo and the analytic model in lockstep (rows of both).
    Both,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ModeArg {
    /// Zero-order hold at --rate, RK4 at --dt.
    Sampled,
    /// Controller inside the ODE, adaptive integration; --rate sets the output grid.
    Continuous,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PlaneArg {
    /// Gravity along the base z axis (the joint axes of the planar arm).
    Horizontal,
    /// Gravity along the base −y axis, in the arm's plane of motion.
    Vertical,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ReferenceArg {
    /// q1d = [0.5 sin t, 0.4 sin 1.5t, …] (arm.md).
    Sinusoid,
    /// A C⁴ rest-to-rest move over the first half of the run.
    RestToRest,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum IntegratorArg {
    /// Explicit Dormand–Prince 8(5,3).
    Dop853,
    /// Implicit Radau IIA of order 5, for the stiff loops of large stiffnesses.
    Radau5,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum FormatArg {
    /// A table per run.
    Table,
    /// A JSON array of rows.
    Json,
}

#[derive(Debug, Clone, Args)]
struct RunArgs {
    /// Robot description: a TOML file beside its URDF.
    #[arg(long, value_name = "TOML", default_value = "models/arm2.toml")]
    model: PathBuf,
    /// Simulator.
    #[arg(long, value_enum, default_value_t = EngineArg::Analytic)]
    engine: EngineArg,
    /// Law(s): all, or comma-separated names among slotine-li, decoupling, backstepping,
    /// backstepping-robust, passivity-lb, passivity, adaptive-backstepping.
    #[arg(long, value_name = "NAME|all", default_value = "all")]
    controller: String,
    /// Joint stiffness: a set of the model file (e.g. A, B) or values k1,k2,… in N·m/rad.
    /// Repeatable. Default: every set of the model file.
    #[arg(long, value_name = "SET|K1,K2,…")]
    stiffness: Vec<String>,
    /// Simulated time per run, s.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Control rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Largest RK4 step of the plant in sampled mode, s.
    #[arg(long, default_value_t = 1e-3)]
    dt: f64,
    /// How the controller meets the plant.
    #[arg(long, value_enum, default_value_t = ModeArg::Sampled)]
    mode: ModeArg,
    /// Plane of motion.
    #[arg(long, value_enum, default_value_t = PlaneArg::Horizontal)]
    plane: PlaneArg,
    /// Desired trajectory.
    #[arg(long, value_enum, default_value_t = ReferenceArg::Sinusoid)]
    reference: ReferenceArg,
    /// Adaptive method of continuous mode.
    #[arg(long, value_enum, default_value_t = IntegratorArg::Dop853)]
    integrator: IntegratorArg,
    /// Relative tolerance of continuous mode.
    #[arg(long, default_value_t = 1e-9)]
    rtol: f64,
    /// Absolute tolerance of continuous mode.
    #[arg(long, default_value_t = 1e-11)]
    atol: f64,
    /// Unmodelled effect NAME[=VALUE] on the MuJoCo side (repeatable): damping, friction,
    /// coupling, stiffness, rotor-inertia, payload (model effects); saturation, noise,
    /// delay (loop effects, also on --engine analytic).
    #[arg(long = "effect", value_name = "NAME[=VALUE]")]
    effects: Vec<String>,
    /// Seed of the measurement noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Relative error of every controller's link parameters (masses and inertias times
    /// 1 + E in its model; the plant keeps the true ones), e.g. 0.5 or -0.5.
    #[arg(
        long,
        value_name = "E",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    parameter_error: f64,
    /// Output format of the summary.
    #[arg(long, value_enum, default_value_t = FormatArg::Table)]
    format: FormatArg,
    /// Write the time series of a single-controller run as CSV (default path under --out).
    #[arg(long, value_name = "PATH", num_args = 0..=1, default_missing_value = "")]
    csv: Option<PathBuf>,
    /// Write the MCAP recording here (default: <out>/<robot>-<engine>-<mode>.mcap).
    #[arg(long, value_name = "PATH", conflicts_with = "no_mcap")]
    mcap: Option<PathBuf>,
    /// Write no MCAP recording.
    #[arg(long)]
    no_mcap: bool,
    /// Folder for outputs without an explicit path.
    #[arg(long, value_name = "DIR", default_value = "logs")]
    out: PathBuf,
}

/// Exit code of a single run that diverged (its outputs are written).
const DIVERGED: u8 = 3;

/// Runs the parsed command line.
pub fn execute(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Some(Command::Run(args)) => run(args),
        Some(Command::Paper(args)) => paper(args),
        Some(Command::Noise(args)) => noise(args),
        Some(Command::Robustness(args)) => robustness(args),
        Some(Command::Sampling(args)) => sampling(args),
        Some(Command::Model(ModelCommand::Mjcf(args))) => mjcf(args),
        None => run(cli.run),
    }
}

impl StudyArgs {
    fn setup(self, study: &str) -> anyhow::Result<Setup> {
        let description = Description::load(&self.model)?;
        Ok(Setup {
            description,
            plane: plane(self.plane),
            out: self.out.unwrap_or_else(|| Path::new("logs").join(study)),
            progress: true,
            stop: Stop::new(interruption()?),
            provenance: [(
                "command".to_string(),
                std::env::args().collect::<Vec<_>>().join(" "),
            )]
            .into(),
        })
    }
}

/// Prints a study's outputs and how long it took; the exit code says whether a signal
/// stopped it.
fn finish(setup: &Setup, files: &[PathBuf], started: Instant) -> ExitCode {
    for f in files {
        println!("wrote {}", f.display());
    }
    println!(
        "outputs in {} ({:.1} s)",
        setup.out.display(),
        started.elapsed().as_secs_f64()
    );
    stopped(&setup.stop, "the runs ended early").unwrap_or(ExitCode::SUCCESS)
}

/// If a signal asked to stop: says so and returns 128 + the signal.
fn stopped(stop: &Stop, what: &str) -> Option<ExitCode> {
    let signal = stop.requested()?;
    let name = if signal == signal_hook::consts::SIGINT as usize {
        "SIGINT"
    } else {
        "SIGTERM"
    };
    eprintln!("flexjoint: stopped by {name}; {what}, every output closed and readable");
    Some(ExitCode::from(128 + signal as u8))
}

fn paper(args: PaperArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    positive("--k-max", args.k_max)?;
    let setup = args.study.setup("paper")?;
    let options = study::continuity::Options {
        points: args.points,
        k_max: args.k_max,
        step_budget: args.step_budget,
        ..Default::default()
    };
    // The comparison, the adaptation campaign and the sweep share the cores: the sweep
    // fills them while the campaigns' longest runs finish.
    let ((rows, adaptation), sweep) = rayon::join(
        || {
            rayon::join(
                || study::paper::run(&setup, !args.no_mcap),
                || study::adaptation::run(&setup),
            )
        },
        || (args.points > 0).then(|| study::continuity::run(&setup, None, &options)),
    );
    let rows = rows?;
    let mut files = study::paper::write_outputs(&setup, &rows)?;
    let adaptation = adaptation?;
    files.extend(adaptation.write(&setup)?);
    if !args.no_mcap {
        let mcap = setup.file("paper.mcap")?;
        let layout = flexjoint::log::layout::path(&mcap);
        files.extend([mcap, layout]);
    }
    print!("{}", study::paper::metrics_table(&rows).markdown());
    if let Some(path) = &args.golden {
        study::paper::write_golden(path, &rows)?;
        files.push(path.clone());
    }
    if let Some(sweep) = sweep.transpose()? {
        files.extend(sweep.write(&setup)?);
        for fit in sweep
            .fits()
            .iter()
            .filter(|f| f.measure == "peak |u|" || f.measure == "max ‖u − u_SL‖")
        {
            println!(
                "continuity: {} {}, {:?} start: ∝ k^{}",
                fit.controller.equation(),
                fit.measure,
                fit.start,
                fit.exponent.map_or("?".into(), |e| format!("{e:.3}"))
            );
        }
    }
    Ok(finish(&setup, &files, started))
}

fn noise(args: NoiseArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    positive("--rate", args.rate)?;
    positive("--duration", args.duration)?;
    if let Some(bad) = args.levels.iter().find(|l| !(**l >= 0.0 && l.is_finite())) {
        bail!("--levels must be non-negative, got {bad}");
    }
    let options = study::noise::Options {
        levels: args.levels,
        rate: args.rate,
        duration: args.duration,
        seed: args.seed,
        controllers: study_controllers(&args.controller, study::paper::controllers())?,
    };
    let setup = args.study.setup("noise")?;
    let result = study::noise::run(&setup, &options)?;
    let files = result.write(&setup)?;
    Ok(finish(&setup, &files, started))
}

fn robustness(args: RobustnessArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    positive("--rate", args.rate)?;
    positive("--duration", args.duration)?;
    for &e in &args.parameter_error {
        parameter_error(e)?;
    }
    let effects = match args.effects.as_str() {
        "all" => Effect::defaults(),
        list => list
            .split(',')
            .map(Effect::parse)
            .collect::<Result<Vec<_>, _>>()?,
    };
    let options = study::robustness::Options {
        effects,
        parameter_errors: args
            .parameter_error
            .into_iter()
            .filter(|&e| e != 0.0)
            .collect(),
        rate: args.rate,
        duration: args.duration,
        controllers: study_controllers(
            &args.controller,
            study::robustness::Options::default().controllers,
        )?,
    };
    let setup = args.study.setup("robustness")?;
    let result = study::robustness::run(&setup, &options)?;
    let files = result.write(&setup)?;
    Ok(finish(&setup, &files, started))
}

fn sampling(args: SamplingArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    positive("--min-rate", args.min_rate)?;
    positive("--duration", args.duration)?;
    positive("--tolerance", args.tolerance)?;
    if !(args.max_rate > args.min_rate && args.max_rate.is_finite()) {
        bail!(
            "--max-rate must be above --min-rate ({}), got {}",
            args.min_rate,
            args.max_rate
        );
    }
    let options = study::sampling::Options {
        min_rate: args.min_rate,
        max_rate: args.max_rate,
        steps: args.steps,
        duration: args.duration,
        tolerance: args.tolerance,
        controllers: study_controllers(&args.controller, study::paper::controllers())?,
        ..Default::default()
    };
    let setup = args.study.setup("sampling")?;
    let result = study::sampling::run(&setup, &options)?;
    for law in &result.laws {
        println!(
            "{} {} at K = {}: lowest rate {} Hz",
            law.controller.equation(),
            law.controller.name(),
            law.stiffness.name,
            law.threshold.describe()
        );
    }
    let files = result.write(&setup)?;
    Ok(finish(&setup, &files, started))
}

fn plane(arg: PlaneArg) -> Plane {
    match arg {
        PlaneArg::Horizontal => Plane::Horizontal,
        PlaneArg::Vertical => Plane::Vertical,
    }
}

fn mjcf(args: MjcfArgs) -> anyhow::Result<ExitCode> {
    let description = Description::load(&args.model)?;
    let variants = match args.variant {
        None => Variant::ALL.to_vec(),
        Some(VariantArg::Spong) => vec![Variant::Spong],
        Some(VariantArg::Complete) => vec![Variant::Complete],
    };
    for variant in variants {
        let text = mjcf::generate(&description, variant);
        if args.stdout {
            print!("{text}");
        } else {
            let path = mjcf::path(&description, variant);
            std::fs::write(&path, text)
                .with_context(|| format!("cannot write {}", path.display()))?;
            println!("{}", path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn run(args: RunArgs) -> anyhow::Result<ExitCode> {
    let format = args.format;
    let request = args.validate()?;
    let rows = campaign::execute(&request)?;
    match format {
        FormatArg::Table => {
            print!("{}", report::table(&rows));
            if let Some(path) = &request.csv {
                println!("time series: {}", path.display());
            }
            if let Some(path) = &request.mcap {
                println!(
                    "recording: {} (open it in Foxglove with the layout {} beside it)",
                    path.display(),
                    flexjoint::log::layout::path(path).display()
                );
            }
        }
        FormatArg::Json => println!("{}", serde_json::to_string_pretty(&rows)?),
    }
    if let Some(code) = stopped(&request.stop, &format!("{} run(s) reported", rows.len())) {
        return Ok(code);
    }
    // A single run (one law at one stiffness, on one engine or two in lockstep) that
    // diverged is a failed command; in a campaign a divergence is a result among others.
    let single = request.controllers.len() == 1 && request.stiffness_sets.len() == 1;
    let diverged: Vec<&report::Row> = rows.iter().filter(|r| r.diverged()).collect();
    if single && !diverged.is_empty() {
        for r in diverged {
            let (at, signal) = (
                r.diverged_at.unwrap_or(f64::NAN),
                r.diverged_signal.as_deref().unwrap_or(""),
            );
            eprintln!(
                "flexjoint: the {} run of {} diverged at {at} s ({signal}); its outputs are written",
                r.engine, r.controller
            );
        }
        return Ok(ExitCode::from(DIVERGED));
    }
    Ok(ExitCode::SUCCESS)
}

impl RunArgs {
    /// The second validation stage: files loaded, names resolved, numbers checked.
    fn validate(self) -> anyhow::Result<Request> {
        positive("--duration", self.duration)?;
        positive("--rate", self.rate)?;
        positive("--dt", self.dt)?;
        positive("--rtol", self.rtol)?;
        positive("--atol", self.atol)?;
        parameter_error(self.parameter_error)?;
        let description = Description::load(&self.model)?;
        let controllers = parse_controllers(&self.controller)?;
        let stiffness_sets = if self.stiffness.is_empty() {
            description.default_stiffness_sets()
        } else {
            self.stiffness
                .iter()
                .map(|s| description.stiffness_set(s))
                .collect::<Result<_, _>>()?
        };
        let csv = match self.csv {
            None => None,
            Some(_) if controllers.len() != 1 => bail!(
                "--csv needs a single --controller, got {}",
                controllers.len()
            ),
            Some(path) if path.as_os_str().is_empty() => {
                let name = format!("{}-{}.csv", description.name, controllers[0].name());
                Some(output_folder(&self.out)?.join(name))
            }
            Some(path) => Some(path),
        };
        let effects = self
            .effects
            .iter()
            .map(|e| Effect::parse(e))
            .collect::<Result<Vec<_>, _>>()?;
        let mcap = match (self.mcap, self.no_mcap) {
            (_, true) => None,
            (Some(path), false) => Some(path),
            (None, false) => {
                let engine = format!("{:?}", self.engine).to_lowercase();
                let mode = format!("{:?}", self.mode).to_lowercase();
                let name = format!("{}-{engine}-{mode}.mcap", description.name);
                Some(output_folder(&self.out)?.join(name))
            }
        };
        let provenance = [(
            "command".to_string(),
            std::env::args().collect::<Vec<_>>().join(" "),
        )]
        .into();
        let stop = Stop::new(interruption()?);
        Ok(Request {
            description,
            engines: match self.engine {
                EngineArg::Analytic => Engines::Analytic,
                EngineArg::Mujoco => Engines::Mujoco,
                EngineArg::Both => Engines::Both,
            },
            effects,
            seed: self.seed,
            parameter_error: self.parameter_error,
            controllers,
            stiffness_sets,
            plane: plane(self.plane),
            reference: match self.reference {
                ReferenceArg::Sinusoid => ReferenceKind::Sinusoid,
                ReferenceArg::RestToRest => ReferenceKind::RestToRest,
            },
            duration: self.duration,
            timing: Timing {
                mode: match self.mode {
                    ModeArg::Sampled => Mode::Sampled,
                    ModeArg::Continuous => Mode::Continuous,
                },
                rate: self.rate,
                max_dt: self.dt,
                integrator: Integrator {
                    method: match self.integrator {
                        IntegratorArg::Dop853 => Method::Dop853,
                        IntegratorArg::Radau5 => Method::Radau5,
                    },
                    rtol: self.rtol,
                    atol: self.atol,
                    ..Integrator::default()
                },
            },
            csv,
            mcap,
            traces: false,
            provenance,
            stop,
        })
    }
}

/// Turns SIGINT and SIGTERM into a stop request: the runs end at their next tick, the
/// outputs are closed, and the command exits with 128 + the signal. A second signal
/// ends the process at once.
fn interruption() -> anyhow::Result<Arc<AtomicUsize>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = Arc::new(AtomicUsize::new(0));
    let again = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(signal, 128 + signal, again.clone())
            .and_then(|_| signal_hook::flag::register(signal, again.clone()))
            .and_then(|_| signal_hook::flag::register_usize(signal, stop.clone(), signal as usize))
            .context("cannot install the signal handlers")?;
    }
    Ok(stop)
}

/// A relative error of the controllers' link parameters: above −1, so that the masses
/// of their model stay positive.
fn parameter_error(value: f64) -> anyhow::Result<()> {
    if value > -1.0 && value.is_finite() {
        Ok(())
    } else {
        bail!("--parameter-error must be above -1 (the model's masses stay positive), got {value}")
    }
}

fn positive(option: &str, value: f64) -> anyhow::Result<()> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        bail!("{option} must be positive, got {value}")
    }
}

/// A study's `--controller`: `all` is the study's own set (`default`), else the named laws.
fn study_controllers(
    spec: &str,
    default: Vec<ControllerKind>,
) -> anyhow::Result<Vec<ControllerKind>> {
    if spec == "all" {
        Ok(default)
    } else {
        parse_controllers(spec)
    }
}

fn parse_controllers(spec: &str) -> anyhow::Result<Vec<ControllerKind>> {
    if spec == "all" {
        return Ok(ControllerKind::ALL.to_vec());
    }
    spec.split(',')
        .map(|name| {
            ControllerKind::from_name(name.trim()).with_context(|| {
                let known: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
                format!(
                    "unknown controller '{}' (expected all or one of {})",
                    name.trim(),
                    known.join(", ")
                )
            })
        })
        .collect()
}

/// Creates the output folder if needed.
fn output_folder(dir: &Path) -> anyhow::Result<&Path> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }
}
