//! Laws from outside the crate: one registered by the user's crate, and external
//! controllers over the pipe protocol (docs/protocol.md), their Python client included.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use flexjoint::control::external::{Deadlines, External};
use flexjoint::control::{
    Controller, ControllerKind, Gains, Law, Registry, RegistryError, UserLaw,
};
use flexjoint::experiment::campaign::{self, Engines, Request};
use flexjoint::report::Row;
use flexjoint::robot::FlexibleJointRobot;

use crate::util::{description, flexjoint, study_setup};

/// The Python that runs the examples: the project's .venv (which `make test` makes, with
/// numpy) if there is one, else python3 on the PATH; `None` if there is no Python at all.
fn python() -> Option<String> {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let python = match venv.exists() {
        true => venv.to_string_lossy().into_owned(),
        false => "python3".to_string(),
    };
    match Command::new(&python).arg("--version").output() {
        Ok(out) if out.status.success() => Some(python),
        _ => {
            eprintln!("no python3: the Python examples are not tested");
            None
        }
    }
}

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples/python")
        .join(name)
}

/// The external controller `python script args` with short deadlines.
fn external(python: &str, script: &Path, deadlines: Deadlines) -> Law {
    let mut e = External::new(&format!("{python} {}", script.display()));
    e.deadlines = deadlines;
    Law::External(e)
}

/// A short request on arm2 at K = diag(400, 450), samples kept.
fn request(controllers: Vec<Law>, engines: Engines, duration: f64) -> Request {
    let setup = study_setup("external");
    let d = description("arm2.toml");
    let mut request = setup.request(
        Vec::<ControllerKind>::new(),
        vec![d.stiffness_set("B").unwrap()],
        flexjoint::experiment::Timing::paper(flexjoint::experiment::Mode::Sampled),
        duration,
    );
    request.description = d;
    request.controllers = controllers;
    request.engines = engines;
    request.traces = true;
    request
}

fn max_difference(a: &Row, b: &Row) -> f64 {
    let (a, b) = (a.trace.as_ref().unwrap(), b.trace.as_ref().unwrap());
    assert_eq!(a.t.len(), b.t.len());
    let series = |x: &[Vec<f64>], y: &[Vec<f64>]| {
        x.iter()
            .zip(y)
            .flat_map(|(x, y)| x.iter().zip(y).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max)
    };
    series(&a.q1, &b.q1).max(series(&a.u, &b.u))
}

#[test]
fn the_python_port_of_28_gives_the_built_in_trajectory_on_both_engines() {
    let Some(python) = python() else { return };
    let port = external(&python, &example("passivity.py"), Deadlines::default());
    let rows = campaign::execute(&request(
        vec![ControllerKind::Passivity.into(), port],
        Engines::Both,
        1.0,
    ))
    .unwrap();
    let [builtin_a, builtin_m, port_a, port_m] = rows.as_slice() else {
        panic!("{rows:?}")
    };
    for (builtin, port) in [(builtin_a, port_a), (builtin_m, port_m)] {
        assert!(
            port.completed(),
            "{} (make test installs numpy into .venv)",
            port.describe_status()
        );
        assert_eq!(port.trace.as_ref().unwrap().t.len(), 1001);
        let d = max_difference(builtin, port);
        assert!(
            d <= 1e-9,
            "{}: Python (28) is {d:e} off the built-in",
            port.engine
        );
    }
}

#[test]
fn the_python_pd_example_tracks_within_bounds() {
    let Some(python) = python() else { return };
    let pd = external(&python, &example("pd.py"), Deadlines::default());
    let rows = campaign::execute(&request(vec![pd], Engines::Analytic, 2.0)).unwrap();
    assert!(rows[0].completed(), "{}", rows[0].describe_status());
    // A motor PD without a link model tracks the 0.5 rad sinusoid within a rad.
    assert!(
        rows[0].final_error < 1.0 && rows[0].rms_error > 1e-3,
        "{:?}",
        rows[0]
    );
}

/// A controller written inline in Python: `body` runs after the handshake is read.
fn inline(python: &str, name: &str, body: &str) -> Law {
    let dir = crate::util::scratch(&format!("external-{name}"));
    let path = dir.join(format!("{name}.py"));
    let script = format!(
        "import struct, sys, time, math\n\
         i, o = sys.stdin.buffer, sys.stdout.buffer\n\
         magic, version, n, names = struct.unpack('<4sIII', i.read(16))\n\
         i.read(8 * (4 + 6 * n) + names)\n\
         {body}\n"
    );
    std::fs::write(&path, script).unwrap();
    external(
        python,
        &path,
        Deadlines {
            handshake: Duration::from_secs(10),
            exchange: Duration::from_millis(300),
        },
    )
}

const HELLO: &str = "o.write(b'FJCP' + struct.pack('<II', 1, n)); o.flush()";

/// Answers `steps` requests with zero torque, then does `then`.
fn after(steps: usize, then: &str) -> String {
    format!(
        "{HELLO}\nfor k in range({steps}):\n    \
         seq = struct.unpack('<Q', i.read(8 + 8 * (1 + 9 * n))[:8])[0]\n    \
         o.write(struct.pack('<Q', seq) + bytes(8 * n)); o.flush()\n\
         {then}"
    )
}

#[test]
fn a_dead_hung_or_malformed_controller_fails_its_run_and_the_campaign_goes_on() {
    let Some(python) = python() else { return };
    let cases = [
        (
            "dies",
            after(50, "sys.exit(7)"),
            "the controller exited (exit status: 7) at t = 0.05 s",
        ),
        (
            "hangs",
            after(20, "time.sleep(30)"),
            "the controller did not answer within 0.3 s at t = 0.02 s (hung)",
        ),
        (
            "bad-magic",
            "o.write(b'HTTP' + struct.pack('<II', 1, n)); o.flush()".to_string(),
            "malformed handshake: expected the magic FJCP, got \"HTTP\"",
        ),
        (
            "old-version",
            "o.write(b'FJCP' + struct.pack('<II', 0, n)); o.flush()".to_string(),
            "the controller speaks protocol version 0, this harness version 1",
        ),
        (
            "wrong-joints",
            "o.write(b'FJCP' + struct.pack('<II', 1, n + 1)); o.flush()".to_string(),
            "the controller answered for 3 joints, the robot has 2",
        ),
        (
            "prints",
            after(
                3,
                "print('debug: ' * 8); sys.stdout.flush(); time.sleep(30)",
            ),
            "malformed reply at t = 0.003 s: sequence number 3 expected, got",
        ),
        (
            "nan",
            after(
                10,
                "i.read(8 + 8 * (1 + 9 * n)); \
                 o.write(struct.pack('<Q', 10) + struct.pack('<d', math.nan) * n); o.flush(); time.sleep(30)",
            ),
            "non-finite torque from the controller at t = 0.01 s: u_1 = NaN",
        ),
    ];
    let mut controllers: Vec<Law> = cases
        .iter()
        .map(|(name, body, _)| inline(&python, name, body))
        .collect();
    controllers.push(ControllerKind::Passivity.into());
    let rows = campaign::execute(&request(controllers, Engines::Analytic, 0.2)).unwrap();
    for ((name, _, cause), row) in cases.iter().zip(&rows) {
        assert_eq!(row.status, "failed", "{name}: {}", row.describe_status());
        let got = row.failed_cause.as_deref().unwrap();
        assert!(got.starts_with(cause), "{name}: {got}");
    }
    assert!(
        rows.last().unwrap().completed(),
        "the built-in law after them runs"
    );
}

#[test]
fn a_single_failed_run_is_a_failed_command_with_its_cause() {
    let run = flexjoint(&[
        "--no-mcap",
        "--controller",
        "external:sh -c 'exit 4'",
        "--stiffness",
        "B",
        "--duration",
        "0.1",
    ]);
    assert_eq!(run.code, 3, "{}", run.stderr);
    assert_eq!(
        run.stderr.trim(),
        "flexjoint: the analytic run of external:sh -c 'exit 4' failed at 0 s (the controller exited \
         (exit status: 4) before its handshake); its outputs are written"
    );
}

#[test]
fn external_controllers_refuse_continuous_mode() {
    let run = flexjoint(&["--controller", "external:true", "--mode", "continuous"]);
    assert_eq!(run.code, 1);
    assert_eq!(
        run.stderr.trim(),
        "flexjoint: controller 'external:true' is asked once per control period, under a \
         zero-order hold: use --mode sampled"
    );
}

/// A registered law: (28) under another name, built for whatever joint count.
struct Renamed;

impl UserLaw for Renamed {
    fn build<const N: usize>(
        &self,
        model: &FlexibleJointRobot<N>,
        gains: &Gains<N>,
    ) -> Box<dyn Controller<N>> {
        ControllerKind::Passivity.build(model, gains)
    }
}

#[test]
fn a_registered_law_runs_on_any_joint_count_like_the_built_in_it_wraps() {
    let registry = Registry::builtin().register("mine", Renamed).unwrap();
    for model in ["arm2.toml", "arm3.toml"] {
        let mut r = request(
            vec![
                registry.law("mine").unwrap(),
                registry.law("passivity").unwrap(),
            ],
            Engines::Analytic,
            0.5,
        );
        r.description = description(model);
        r.stiffness_sets = r.description.default_stiffness_sets();
        let rows = campaign::execute(&r).unwrap();
        for pair in rows.chunks(2) {
            assert_eq!(
                (pair[0].controller.as_str(), pair[0].equation),
                ("mine", "user")
            );
            assert_eq!(max_difference(&pair[0], &pair[1]), 0.0, "{model}");
        }
    }
}

#[test]
fn registry_names_are_checked() {
    let registry = Registry::builtin();
    for bad in ["passivity", "all", "external", "Upper", "", "a,b", "a b"] {
        assert_eq!(
            registry.clone().register(bad, Renamed).unwrap_err(),
            RegistryError::Name(bad.into())
        );
    }
    let registry = registry.register("mine", Renamed).unwrap();
    assert!(registry.clone().register("mine", Renamed).is_err());
    assert_eq!(registry.all().len(), ControllerKind::ALL.len() + 1);
    assert_eq!(
        registry.law("nope").unwrap_err().to_string(),
        "unknown controller 'nope' (expected all, external:CMD or one of slotine-li, \
         decoupling, backstepping, backstepping-robust, passivity-lb, passivity, \
         adaptive-backstepping, composite, tomei, dlr, mine)"
    );
    assert_eq!(
        registry.law("external: ").unwrap_err(),
        RegistryError::NoCommand
    );
    assert_eq!(
        registry
            .law("external:python3 a.py --gains 1,2")
            .unwrap()
            .name(),
        "external:python3 a.py --gains 1,2"
    );
}
