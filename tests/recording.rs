//! MCAP recordings read back with the mcap crate: channels, schemas, counts, time order,
//! decoded values equal to what the run produced, metadata and attachments; and files
//! left readable by SIGINT, SIGTERM and divergence.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use prost::Message;

use flexjoint::control::ControllerKind;
use flexjoint::experiment::record::Tee;
use flexjoint::experiment::{Recorder, run};
use flexjoint::log::mcap::{EPOCH, McapLog, Provenance, RunInfo, RunLog, log_time};
use flexjoint::log::scene::Scene;
use flexjoint::robot::Plane;

use crate::util::{Keep, SET_B, arm2, description, flexjoint, model_path, sampled, scratch};

/// The mirror of `SignalsMessage` (field numbers in declaration order, checked against
/// the schema in the file below).
#[derive(Clone, PartialEq, Message)]
struct Signals {
    #[prost(double, tag = "1")]
    t: f64,
    #[prost(double, repeated, tag = "2")]
    q1: Vec<f64>,
    #[prost(double, repeated, tag = "3")]
    dq1: Vec<f64>,
    #[prost(double, repeated, tag = "4")]
    q2: Vec<f64>,
    #[prost(double, repeated, tag = "5")]
    dq2: Vec<f64>,
    #[prost(double, repeated, tag = "6")]
    q1d: Vec<f64>,
    #[prost(double, repeated, tag = "7")]
    q1_error: Vec<f64>,
    #[prost(double, repeated, tag = "8")]
    u: Vec<f64>,
    #[prost(double, repeated, tag = "9")]
    u_applied: Vec<f64>,
    #[prost(double, repeated, tag = "10")]
    s1: Vec<f64>,
    #[prost(double, repeated, tag = "11")]
    u_r: Vec<f64>,
    #[prost(double, repeated, tag = "12")]
    q2d: Vec<f64>,
    #[prost(double, repeated, tag = "13")]
    dq2d: Vec<f64>,
    #[prost(double, repeated, tag = "14")]
    ddq2d: Vec<f64>,
    #[prost(double, repeated, tag = "15")]
    s2: Vec<f64>,
    #[prost(double, repeated, tag = "16")]
    e2: Vec<f64>,
    #[prost(double, tag = "17")]
    lyapunov: f64,
    #[prost(double, tag = "18")]
    lyapunov_rate: f64,
    #[prost(double, repeated, tag = "19")]
    z: Vec<f64>,
}

const SIGNALS_FIELDS: [&str; 19] = [
    "t",
    "q1",
    "dq1",
    "q2",
    "dq2",
    "q1d",
    "q1_error",
    "u",
    "u_applied",
    "s1",
    "u_r",
    "q2d",
    "dq2d",
    "ddq2d",
    "s2",
    "e2",
    "lyapunov",
    "lyapunov_rate",
    "z",
];

struct Read {
    bytes: Vec<u8>,
    summary: mcap::Summary,
}

impl Read {
    fn open(path: &Path) -> Read {
        let bytes = std::fs::read(path).unwrap();
        let summary = mcap::Summary::read(&bytes)
            .unwrap()
            .expect("the file has a summary section");
        Read { bytes, summary }
    }

    fn topics(&self) -> BTreeMap<String, (String, String)> {
        self.summary
            .channels
            .values()
            .map(|c| {
                let schema = c.schema.as_ref().map_or(String::new(), |s| s.name.clone());
                (c.topic.clone(), (schema, c.message_encoding.clone()))
            })
            .collect()
    }

    /// Every message, in file order, as (topic, log time, data).
    fn messages(&self) -> Vec<(String, u64, Vec<u8>)> {
        mcap::MessageStream::new(&self.bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.topic.clone(), m.log_time, m.data.into_owned())
            })
            .collect()
    }

    fn metadata(&self, name: &str) -> BTreeMap<String, String> {
        let index = self
            .summary
            .metadata_indexes
            .iter()
            .find(|i| i.name == name)
            .unwrap_or_else(|| panic!("no metadata {name}"));
        mcap::read::metadata(&self.bytes, index).unwrap().metadata
    }
}

#[test]
fn a_recording_holds_every_sample_of_the_run_as_it_was_produced() {
    let dir = scratch("recording-values");
    let path = dir.join("run.mcap");
    let d = description("arm2.toml");
    let (robot, gains) = arm2(&SET_B, Plane::Horizontal);
    let scenario = sampled(&robot, &gains, ControllerKind::PassivityLb, 0.5);
    let log = McapLog::create(
        &path,
        &d,
        &Provenance {
            entries: [("command".into(), "test".into())].into(),
        },
    )
    .unwrap();
    let scene = Scene::new(&d);
    let info = RunInfo {
        name: "passivity_lb/B".into(),
        metadata: gains.describe(),
        effects: ("analytic".into(), vec!["none".into()]),
        noise: false,
    };
    let mut recording = RunLog::<2>::new(&log, &scene, info).unwrap();
    let mut keep = Keep::<2>::default();
    let outcome = run(
        &scenario,
        &mut Tee(vec![&mut keep as &mut dyn Recorder<2>, &mut recording]),
    )
    .unwrap();
    let row = flexjoint::report::Row::new(
        ControllerKind::PassivityLb,
        &d.stiffness_sets[1],
        Plane::Horizontal,
        &scenario.timing,
        0.5,
        outcome,
    );
    recording.finish(std::slice::from_ref(&row)).unwrap();
    log.finish().unwrap();

    let read = Read::open(&path);
    let topics = read.topics();
    let expected: BTreeMap<String, (String, String)> = [
        (
            "/passivity_lb/B/analytic/signals",
            "signalsmessage.SignalsMessage",
        ),
        ("/passivity_lb/B/tf", "foxglove.FrameTransforms"),
        ("/passivity_lb/B/scene", "foxglove.SceneUpdate"),
        ("/passivity_lb/B/effects", "effectsmessage.EffectsMessage"),
        ("/passivity_lb/B/summary", "summarymessage.SummaryMessage"),
    ]
    .into_iter()
    .map(|(t, s)| (t.to_string(), (s.to_string(), "protobuf".to_string())))
    .collect();
    assert_eq!(topics, expected);

    // The schema Foxglove reads has the fields the mirror above decodes.
    let schema = read
        .summary
        .schemas
        .values()
        .find(|s| s.name == "signalsmessage.SignalsMessage")
        .unwrap();
    assert_eq!(schema.encoding, "protobuf");
    let set = prost_types::FileDescriptorSet::decode(&*schema.data).unwrap();
    let message = set
        .file
        .iter()
        .flat_map(|f| &f.message_type)
        .find(|m| m.name() == "SignalsMessage")
        .unwrap();
    let fields: Vec<(&str, i32)> = message
        .field
        .iter()
        .map(|f| (f.name(), f.number()))
        .collect();
    let mirror: Vec<(&str, i32)> = SIGNALS_FIELDS
        .iter()
        .enumerate()
        .map(|(i, &n)| (n, i as i32 + 1))
        .collect();
    assert_eq!(fields, mirror);

    let messages = read.messages();
    let mut counts: HashMap<&str, usize> = HashMap::new();
    let mut last: HashMap<&str, u64> = HashMap::new();
    for (topic, time, _) in &messages {
        *counts.entry(topic).or_default() += 1;
        let previous = last.insert(topic, *time).unwrap_or(0);
        assert!(
            *time >= previous && *time >= EPOCH,
            "{topic}: log time {time} after {previous}"
        );
    }
    assert_eq!(counts["/passivity_lb/B/analytic/signals"], 501);
    assert_eq!(counts["/passivity_lb/B/tf"], 51, "100 Hz over 0.5 s");
    assert_eq!(counts["/passivity_lb/B/scene"], 1);
    assert_eq!(counts["/passivity_lb/B/effects"], 1);
    assert_eq!(counts["/passivity_lb/B/summary"], 1);
    let stats = read.summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count as usize, messages.len());
    assert!(
        !read.summary.chunk_indexes.is_empty(),
        "chunk indexes let readers seek"
    );
    assert!(
        read.summary
            .chunk_indexes
            .iter()
            .all(|c| c.compression == "lz4")
    );

    // Every decoded sample equals what the run produced, bit for bit.
    let signals: Vec<(u64, Signals)> = messages
        .iter()
        .filter(|(t, _, _)| t.ends_with("/signals"))
        .map(|(_, time, data)| (*time, Signals::decode(data.as_slice()).unwrap()))
        .collect();
    assert_eq!(signals.len(), keep.0.len());
    for ((time, m), k) in signals.iter().zip(&keep.0) {
        assert_eq!(*time, log_time(k.t));
        assert_eq!(m.t, k.t);
        assert_eq!(m.q1.as_slice(), k.state.q1.as_slice());
        assert_eq!(m.dq1.as_slice(), k.state.dq1.as_slice());
        assert_eq!(m.q2.as_slice(), k.state.q2.as_slice());
        assert_eq!(m.dq2.as_slice(), k.state.dq2.as_slice());
        assert_eq!(m.q1d.as_slice(), k.reference.d[0].as_slice());
        assert_eq!(m.u.as_slice(), k.output.u.as_slice());
        assert!(
            m.u_applied.is_empty(),
            "no loop effect: the applied torque is u"
        );
        let sig = &k.output.signals;
        assert_eq!(m.q1_error.as_slice(), sig.q1_error.as_slice());
        assert_eq!(m.s1.as_slice(), sig.s1.as_slice());
        assert_eq!(m.u_r.as_slice(), sig.u_r.as_slice());
        assert_eq!(m.q2d.as_slice(), sig.q2d.unwrap()[0].as_slice());
        assert_eq!(m.ddq2d.as_slice(), sig.q2d.unwrap()[2].as_slice());
        assert_eq!(m.s2.as_slice(), sig.s2.unwrap().as_slice());
        assert_eq!(m.e2.as_slice(), sig.e2.unwrap().as_slice());
        assert_eq!(
            (m.lyapunov, m.lyapunov_rate),
            (sig.lyapunov, sig.lyapunov_rate)
        );
        assert_eq!(m.z.as_slice(), k.z.as_slice());
    }

    // The 3D view: transforms stamped with simulation time, one per frame of the arm.
    let (_, time, data) = messages
        .iter()
        .find(|(t, _, _)| t.ends_with("/tf"))
        .unwrap();
    let tf = foxglove::messages::FrameTransforms::decode(data.as_slice()).unwrap();
    let children: Vec<&str> = tf
        .transforms
        .iter()
        .map(|f| f.child_frame_id.as_str())
        .collect();
    assert_eq!(
        children,
        [
            "passivity_lb/B/analytic/base",
            "passivity_lb/B/analytic/link1",
            "passivity_lb/B/analytic/joint1_rotor",
            "passivity_lb/B/analytic/link2",
            "passivity_lb/B/analytic/joint2_rotor"
        ]
    );
    let stamp = tf.transforms[1].timestamp.unwrap();
    assert_eq!(
        stamp.sec() as u64 * 1_000_000_000 + stamp.nsec() as u64,
        *time
    );

    // Provenance: metadata records and the model files attached.
    let header = read.metadata("flexjoint");
    assert_eq!(header["command"], "test");
    assert_eq!(header["flexjoint.version"], env!("CARGO_PKG_VERSION"));
    assert!(!header["flexjoint.revision"].is_empty());
    assert_eq!(header["epoch"], "log time = simulation time + 1 s");
    let urdf = std::fs::read(model_path("arm2.urdf")).unwrap();
    use sha2::Digest;
    let digest: String = sha2::Sha256::digest(&urdf)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(header["file.arm2.urdf.sha256"], digest);
    let run_record = read.metadata("run passivity_lb/B");
    assert_eq!(run_record["gains.b1"], "[0.5, 0.05]");
    let summary = read.metadata("summary passivity_lb/B/analytic");
    assert_eq!(summary["status"], "\"completed\"");
    let attached: BTreeMap<String, Vec<u8>> = read
        .summary
        .attachment_indexes
        .iter()
        .map(|i| {
            let a = mcap::read::attachment(&read.bytes, i).unwrap();
            (a.name.clone(), a.data.into_owned())
        })
        .collect();
    assert_eq!(
        attached.keys().collect::<Vec<_>>(),
        ["arm2-complete.xml", "arm2.toml", "arm2.urdf", "arm2.xml"]
    );
    assert_eq!(attached["arm2.urdf"], urdf);
}

#[cfg(feature = "mujoco")]
#[test]
fn a_lockstep_recording_has_both_arms_and_their_differences() {
    let dir = scratch("recording-lockstep");
    let path = dir.join("both.mcap");
    let csv = dir.join("both.csv");
    let run = flexjoint(&[
        "--engine",
        "both",
        "--controller",
        "passivity",
        "--stiffness",
        "B",
        "--duration",
        "0.2",
        "--effect",
        "noise",
        "--mcap",
        path.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let read = Read::open(&path);
    let topics: Vec<String> = read.topics().into_keys().collect();
    assert_eq!(
        topics,
        [
            "/passivity/B/analytic/signals",
            "/passivity/B/difference",
            "/passivity/B/effects",
            "/passivity/B/mujoco/measured",
            "/passivity/B/mujoco/signals",
            "/passivity/B/scene",
            "/passivity/B/summary",
            "/passivity/B/tf",
        ]
    );
    let messages = read.messages();
    let count = |topic: &str| messages.iter().filter(|(t, _, _)| t == topic).count();
    assert_eq!(count("/passivity/B/difference"), 201);
    assert_eq!(count("/passivity/B/mujoco/measured"), 201);
    assert_eq!(count("/passivity/B/summary"), 2, "one per engine");
    assert_eq!(count("/passivity/B/scene"), 2, "one per arm");
    // The CSV files of both streams hold the same samples as the recording.
    let mujoco_csv = std::fs::read_to_string(dir.join("both-mujoco.csv")).unwrap();
    let first_u: f64 = mujoco_csv
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(5)
        .unwrap()
        .parse()
        .unwrap();
    let (_, _, data) = messages
        .iter()
        .find(|(t, _, _)| t == "/passivity/B/mujoco/signals")
        .unwrap();
    assert_eq!(Signals::decode(data.as_slice()).unwrap().u[0], first_u);
    assert!(dir.join("both-analytic.csv").exists());
}

/// Starts a long run of the real binary, stops it with `signal` once the recording has
/// grown, and checks that the file is complete and readable up to the stop.
fn stop_with(signal: &str, code: i32) {
    let dir = scratch(&format!("recording-{signal}"));
    let path = dir.join("stopped.mcap");
    let child = Command::new(env!("CARGO_BIN_EXE_flexjoint"))
        .args([
            "--controller",
            "passivity",
            "--stiffness",
            "B",
            "--duration",
            "100000",
            "--max-samples",
            "1e9",
            "--mcap",
            path.to_str().unwrap(),
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    // Until it is closed, the recording has its partial name (see `flexjoint::output`).
    let partial = dir.join("stopped.partial.mcap");
    while std::fs::metadata(&partial).map_or(0, |m| m.len()) < 2_000_000 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the recording does not grow"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    assert_eq!(
        output.status.code(),
        Some(code),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains(&format!("stopped by SIG{signal}")),
        "{stderr}"
    );

    let read = Read::open(&path);
    let messages = read.messages();
    let signals: Vec<Signals> = messages
        .iter()
        .filter(|(t, _, _)| t.ends_with("/signals"))
        .map(|(_, _, d)| Signals::decode(d.as_slice()).unwrap())
        .collect();
    assert!(signals.len() > 1000, "{} samples", signals.len());
    assert!(
        signals
            .windows(2)
            .all(|w| (w[1].t - w[0].t - 1e-3).abs() < 1e-9),
        "no sample is missing up to the stop"
    );
    let summary = messages
        .iter()
        .filter(|(t, _, _)| t.ends_with("/summary"))
        .count();
    assert_eq!(summary, 1, "the run's summary is written at the stop");
    assert_eq!(
        read.summary.stats.as_ref().unwrap().message_count as usize,
        messages.len()
    );
}

#[test]
fn sigint_leaves_a_readable_recording() {
    stop_with("INT", 130);
}

#[test]
fn sigterm_leaves_a_readable_recording() {
    stop_with("TERM", 143);
}

#[test]
fn a_diverged_run_leaves_a_readable_recording() {
    let dir = scratch("recording-diverged");
    let path = dir.join("diverged.mcap");
    let run = flexjoint(&[
        "--controller",
        "backstepping",
        "--stiffness",
        "B",
        "--mcap",
        path.to_str().unwrap(),
    ]);
    assert_eq!(run.code, 3, "{}", run.stderr);
    let read = Read::open(&path);
    let messages = read.messages();
    let signals = messages
        .iter()
        .filter(|(t, _, _)| t.ends_with("/signals"))
        .count();
    assert!(
        (3..=20).contains(&signals),
        "{signals} samples up to the divergence"
    );
    assert_eq!(
        read.metadata("summary backstepping/B/analytic")["status"],
        "\"diverged\""
    );
}

#[test]
fn an_unwritable_recording_path_is_an_error_before_anything_runs() {
    let run = flexjoint(&[
        "--controller",
        "passivity",
        "--mcap",
        "/nonexistent/dir/x.mcap",
    ]);
    assert_eq!(run.code, 1);
    assert_eq!(
        run.stderr.trim_end(),
        "flexjoint: cannot write /nonexistent/dir/x.mcap: No such file or directory (os error 2)"
    );
}

/// The Foxglove layout in models/ addresses topics of the default job's recording.
#[cfg(feature = "mujoco")]
#[test]
fn the_foxglove_layout_addresses_the_default_jobs_topics() {
    let dir = scratch("recording-layout");
    let path = dir.join("default.mcap");
    let run = flexjoint(&[
        "--engine",
        "mujoco",
        "--duration",
        "0.05",
        "--mcap",
        path.to_str().unwrap(),
    ]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let topics: Vec<String> = Read::open(&path).topics().into_keys().collect();
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model_path("foxglove-layout.json")).unwrap())
            .unwrap();
    let panels = layout["configById"].as_object().unwrap();
    let mut addressed = 0;
    for (id, config) in panels {
        if id.starts_with("Plot!") {
            for p in config["paths"].as_array().unwrap() {
                let value = p["value"].as_str().unwrap();
                let topic = &value[..value.find('.').unwrap()];
                assert!(
                    topics.iter().any(|t| t == topic),
                    "{id} plots {value}, but the recording has no {topic}"
                );
                addressed += 1;
            }
        } else {
            for topic in config["topics"].as_object().unwrap().keys() {
                assert!(
                    topics.contains(topic),
                    "{id} shows {topic}, which the recording lacks"
                );
                addressed += 1;
            }
        }
    }
    assert!(addressed >= 10, "{addressed} paths");
    let mosaic = layout["layout"].to_string();
    for id in panels.keys() {
        assert!(
            mosaic.contains(id.as_str()),
            "panel {id} is not placed in the layout"
        );
    }
}
