//! The command line: clap types, and their validation into library requests.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize};

use anyhow::{Context, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};

use flexjoint::control::ControllerKind;
use flexjoint::effects::Effect;
use flexjoint::engine::continuous::Integrator;
use flexjoint::experiment::campaign::{self, Engines, ReferenceKind, Request};
use flexjoint::experiment::{Mode, Stop, Timing};
use flexjoint::report;
use flexjoint::robot::mjcf::{self, Variant};
use flexjoint::robot::{Description, Plane};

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
    /// Model files derived from a robot description.
    #[command(subcommand)]
    Model(ModelCommand),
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
    /// backstepping-robust, passivity-lb, passivity.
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
        Some(Command::Model(ModelCommand::Mjcf(args))) => mjcf(args),
        None => run(cli.run),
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
                    "recording: {} (open it in Foxglove with the layout models/foxglove-layout.json)",
                    path.display()
                );
            }
        }
        FormatArg::Json => println!("{}", serde_json::to_string_pretty(&rows)?),
    }
    if let Some(signal) = request.stop.requested() {
        let name = if signal == signal_hook::consts::SIGINT as usize {
            "SIGINT"
        } else {
            "SIGTERM"
        };
        eprintln!(
            "flexjoint: stopped by {name}; {} run(s) reported, every output closed and readable",
            rows.len()
        );
        return Ok(ExitCode::from(128 + signal as u8));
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
        if !(self.parameter_error > -1.0 && self.parameter_error.is_finite()) {
            bail!(
                "--parameter-error must be above -1 (the model's masses stay positive), got {}",
                self.parameter_error
            );
        }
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
            plane: match self.plane {
                PlaneArg::Horizontal => Plane::Horizontal,
                PlaneArg::Vertical => Plane::Vertical,
            },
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
                    rtol: self.rtol,
                    atol: self.atol,
                    ..Integrator::default()
                },
            },
            csv,
            mcap,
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

fn positive(option: &str, value: f64) -> anyhow::Result<()> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        bail!("{option} must be positive, got {value}")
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
