//! Campaign files (issue 13): loading and its error messages, stable run ids, seeded
//! draws, the table's round trip through Parquet and CSV, resuming after SIGINT and
//! SIGKILL, shards and their merge, the Slurm scripts. The real Slurm cluster runs in
//! `make slurm-check`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use flexjoint::control::Registry;
use flexjoint::experiment::matrix::Campaign;
use flexjoint::experiment::store::{self, COLUMNS, Execution, Shard};
use flexjoint::log::table::Cell;

use crate::util::{error_of, flexjoint, scratch};

const BIN: &str = env!("CARGO_BIN_EXE_flexjoint");

/// The campaign of `make slurm-check`: 16 runs of 1 s.
fn check_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/campaigns/check.toml")
}

/// A campaign file in `dir` with `body`.
fn campaign(dir: &Path, body: &str) -> PathBuf {
    let path = dir.join("c.toml");
    std::fs::write(&path, body).unwrap();
    path
}

fn load_error(body: &str) -> String {
    let dir = scratch("campaign-errors");
    let path = campaign(&dir, body);
    match Campaign::load(&path, &Registry::builtin()) {
        Ok(_) => panic!("{body} loaded"),
        Err(e) => e
            .to_string()
            .replace(&format!("{}", path.display()), "c.toml"),
    }
}

#[test]
fn a_campaign_file_with_bad_values_is_refused_with_the_key_named() {
    let cases = [
        (
            "[matrix]\ncontroller = [\"pasivity\"]\n",
            "c.toml: matrix.controller: unknown controller 'pasivity' (expected all, external:CMD or one of slotine-li, decoupling, backstepping, backstepping-robust, passivity-lb, passivity, adaptive-backstepping, composite, tomei, dlr)",
        ),
        (
            "[matrix]\ncontroller = []\n",
            "c.toml: matrix.controller: the list is empty: no run would run",
        ),
        (
            "[matrix]\ncontroller = [\"passivity\", \"passivity\"]\n",
            "c.toml: matrix.controller: gives 'passivity' twice",
        ),
        (
            "[matrix]\ncontroller = [\"passivity\"]\nrate = [0.0]\n",
            "c.toml: matrix.rate: must be positive, got 0",
        ),
        (
            "[matrix]\ncontroller = [\"passivity\"]\neffects = [\"frction\"]\n",
            "c.toml: matrix.effects: unknown effect 'frction' (expected one of damping, friction, coupling, stiffness, rotor-inertia, payload, saturation, noise, delay, joint-limits)",
        ),
        (
            "[matrix]\ncontroller = [\"passivity\"]\n[monte_carlo]\ndraws = 3\nlink_error = { distribution = \"uniform\", low = 0.3, high = -0.3 }\n",
            "c.toml: monte_carlo.link_error: low (0.3) is above high (-0.3)",
        ),
        (
            "[matrix]\ncontroller = [\"passivity\"]\n[monte_carlo]\ndraws = 3\nlink_error = { distribution = \"cauchy\" }\n",
            "c.toml: monte_carlo.link_error: unknown distribution 'cauchy' (expected uniform or normal)",
        ),
        (
            "[matrix]\ncontroller = [\"passivity\"]\nstiffness_set = [\"C\"]\n",
            "c.toml: matrix.stiffness_set: unknown stiffness set 'C' (the model defines 'A', 'B')",
        ),
        (
            "[[matrix]]\ncontroller = [\"passivity\"]\n[[matrix]]\ncontroller = [\"passivity\"]\nstiffness_set = [\"A\"]\n",
            "c.toml: matrix: runs 0 and 2 are the same run (arm2 passivity at A): two [[matrix]] tables overlap",
        ),
        (
            "[matrix]\ncontroller = [\"passivity\"]\n[output]\nconverged_final_error = 0.0\n",
            "c.toml: output.converged_final_error: must be positive, got 0",
        ),
        (
            "[matrix]\ncontroller = [\"passivity\"]\neffects = [\"coupling\"]\n",
            "c.toml: run 0 (arm2 passivity at A with coupling): effect 'coupling' changes the MuJoCo model: use --engine mujoco or both",
        ),
    ];
    for (body, expected) in cases {
        assert_eq!(load_error(body), expected, "{body}");
    }
    // TOML syntax and unknown keys: located.
    let e = load_error("[matrix]\ncontroler = [\"passivity\"]\n");
    assert!(
        e.starts_with("c.toml:2:1: unknown field `controler`"),
        "{e}"
    );
}

#[test]
fn the_command_refuses_a_bad_file_on_one_line() {
    let dir = scratch("campaign-cli-errors");
    let path = campaign(
        &dir,
        "[matrix]\ncontroller = [\"passivity\"]\nduration = [-1.0]\n",
    );
    let line = error_of(&["campaign", path.to_str().unwrap()], 1);
    assert_eq!(
        line,
        format!(
            "flexjoint: {}: matrix.duration: must be positive, got -1",
            path.display()
        )
    );
    let line = error_of(&["campaign", "no/such.toml"], 1);
    assert_eq!(
        line,
        "flexjoint: cannot read no/such.toml: No such file or directory (os error 2)"
    );
    let line = error_of(
        &["campaign", check_file().to_str().unwrap(), "--shard", "4/4"],
        1,
    );
    assert_eq!(
        line,
        "flexjoint: --shard takes i/N with 0 ≤ i < N (e.g. 0/4), got '4/4'"
    );
}

#[test]
fn run_ids_are_stable_distinct_and_independent_of_position() {
    let c = Campaign::load(&check_file(), &Registry::builtin()).unwrap();
    let runs = c.runs();
    assert_eq!(runs.len(), 16);
    let ids: Vec<String> = runs.iter().map(|r| r.id()).collect();
    let again: Vec<String> = Campaign::load(&check_file(), &Registry::builtin())
        .unwrap()
        .runs()
        .iter()
        .map(|r| r.id())
        .collect();
    assert_eq!(ids, again);
    let mut unique = ids.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), ids.len());
    // More draws: the first four draws keep their ids (they do not depend on the count).
    let dir = scratch("campaign-ids");
    let text = std::fs::read_to_string(check_file())
        .unwrap()
        .replace("draws = 4", "draws = 6");
    let grown = Campaign::load(&campaign(&dir, &text), &Registry::builtin())
        .unwrap()
        .runs();
    assert_eq!(grown.len(), 24);
    for r in &runs {
        assert!(
            grown.iter().any(|g| g.id() == r.id()),
            "{} lost its id",
            r.label()
        );
    }
}

#[test]
fn draws_are_seeded_bounded_and_common_to_every_cell() {
    let runs = Campaign::load(&check_file(), &Registry::builtin())
        .unwrap()
        .runs();
    for r in &runs {
        let d = r.draw.as_ref().unwrap();
        assert_eq!(d.link_errors.len(), 2);
        assert!(d.link_errors.iter().all(|e| (-0.3..=0.3).contains(e)));
        // Draw d is the same in every cell of the matrix.
        let first = runs
            .iter()
            .find(|o| o.draw.as_ref().unwrap().index == d.index)
            .unwrap();
        assert_eq!(first.draw, r.draw);
    }
    let distinct: std::collections::BTreeSet<u64> = runs
        .iter()
        .map(|r| r.draw.as_ref().unwrap().link_errors[0].to_bits())
        .collect();
    assert_eq!(distinct.len(), 4, "four different draws");
}

/// Runs `check.toml` into `out` (in process), whole or one shard.
fn execute(out: &Path, shard: Shard) -> store::Summary {
    let c = Campaign::load(&check_file(), &Registry::builtin()).unwrap();
    store::execute(
        &c,
        &Execution {
            out: out.to_path_buf(),
            shard,
            stop: Default::default(),
            progress: Default::default(),
        },
    )
    .unwrap()
}

fn bytes(path: PathBuf) -> Vec<u8> {
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The check campaign's Parquet bytes, CSV bytes and rows.
type Reference = (Vec<u8>, Vec<u8>, Vec<Vec<Cell>>);

/// The check campaign's table, computed once per test binary run.
fn reference_table() -> &'static Reference {
    static TABLE: std::sync::OnceLock<Reference> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let out = scratch("campaign-reference");
        let summary = execute(&out, Shard::ALL);
        assert_eq!(
            (summary.runs, summary.skipped, summary.recorded),
            (16, 0, 16)
        );
        (
            bytes(out.join("check.parquet")),
            bytes(out.join("check.csv")),
            summary.rows,
        )
    })
}

#[test]
fn the_table_holds_every_run_and_reads_back_from_parquet_and_csv() {
    let (parquet, csv, rows) = reference_table();
    assert_eq!(rows.len(), 16, "one row per run (analytic engine)");
    let status = store::column("status");
    assert!(
        rows.iter()
            .all(|r| r[status] == Cell::Text("completed".into()))
    );
    // Parquet: read it back with the arrow reader; every cell equals the one written.
    let copy = scratch("campaign-parquet").join("check.parquet");
    std::fs::write(&copy, parquet).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
        std::fs::File::open(&copy).unwrap(),
    )
    .unwrap()
    .with_batch_size(1 << 16)
    .build()
    .unwrap();
    let batches: Vec<_> = reader.map(Result::unwrap).collect();
    assert_eq!(batches.len(), 1);
    let batch = &batches[0];
    assert_eq!(batch.num_rows(), rows.len());
    assert_eq!(batch.num_columns(), COLUMNS.len());
    use arrow_array::Array;
    use arrow_array::cast::AsArray;
    use arrow_array::types::{Float64Type, UInt64Type};
    for (c, (name, _)) in COLUMNS.iter().enumerate() {
        assert_eq!(batch.schema().field(c).name(), name);
        let column = batch.column(c);
        for (r, row) in rows.iter().enumerate() {
            let ok = match &row[c] {
                Cell::Text(s) => column.as_string::<i32>().value(r) == s,
                Cell::OptionalText(s) => {
                    (column.is_null(r) && s.is_none())
                        || s.as_deref() == Some(column.as_string::<i32>().value(r))
                }
                Cell::Number(x) => {
                    column.as_primitive::<Float64Type>().value(r).to_bits() == x.to_bits()
                }
                Cell::OptionalNumber(x) => match x {
                    None => column.is_null(r),
                    Some(x) => {
                        column.as_primitive::<Float64Type>().value(r).to_bits() == x.to_bits()
                    }
                },
                Cell::Count(n) => column.as_primitive::<UInt64Type>().value(r) == *n,
                Cell::OptionalCount(n) => match n {
                    None => column.is_null(r),
                    Some(n) => column.as_primitive::<UInt64Type>().value(r) == *n,
                },
                Cell::Numbers(v) => {
                    let list = column.as_list::<i32>().value(r);
                    let list = list.as_primitive::<Float64Type>();
                    list.len() == v.len()
                        && v.iter()
                            .enumerate()
                            .all(|(i, x)| list.value(i).to_bits() == x.to_bits())
                }
            };
            assert!(ok, "column {name}, row {r}: {:?}", row[c]);
        }
    }
    // CSV: a header of the columns, one line per row, each number reading back exactly.
    let csv = String::from_utf8(csv.clone()).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    let header: Vec<&str> = COLUMNS.iter().map(|(n, _)| *n).collect();
    assert_eq!(lines[0], header.join(","));
    assert_eq!(lines.len(), rows.len() + 1);
    let rms = store::column("rms_error");
    for (line, row) in lines[1..].iter().zip(rows) {
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), COLUMNS.len(), "{line}");
        let Cell::Number(x) = row[rms] else { panic!() };
        assert_eq!(fields[rms].parse::<f64>().unwrap().to_bits(), x.to_bits());
    }
}

#[test]
fn shards_merge_into_the_unsharded_table_byte_for_byte() {
    let (parquet, csv, _) = reference_table();
    let dir = scratch("campaign-shards");
    let shards: Vec<PathBuf> = (0..3).map(|i| dir.join(format!("shard-{i}"))).collect();
    for (i, out) in shards.iter().enumerate() {
        let s = execute(out, Shard { index: i, count: 3 });
        assert_eq!(s.runs, [6, 5, 5][i]);
    }
    // Two shards only: the merge names what is missing.
    let line = error_of(
        &[
            "merge",
            shards[0].to_str().unwrap(),
            shards[1].to_str().unwrap(),
            "--out",
            dir.join("partial").to_str().unwrap(),
        ],
        1,
    );
    assert_eq!(
        line,
        "flexjoint: merge: 5 of the 16 runs are in none of the folders (the first: run 2, id "
            .to_string()
            + &Campaign::load(&check_file(), &Registry::builtin())
                .unwrap()
                .runs()[2]
                .id()
            + ")"
    );
    let merged = dir.join("merged");
    let mut args = vec!["merge"];
    args.extend(shards.iter().map(|s| s.to_str().unwrap()));
    args.extend(["--out", merged.to_str().unwrap()]);
    let run = flexjoint(&args);
    assert_eq!(run.code, 0, "{}", run.stderr);
    assert!(
        bytes(merged.join("check.parquet")) == *parquet,
        "Parquet differs"
    );
    assert!(bytes(merged.join("check.csv")) == *csv, "CSV differs");
}

#[test]
fn a_folder_of_another_campaign_is_refused() {
    let dir = scratch("campaign-other");
    let out = dir.join("out");
    execute(&out, Shard { index: 0, count: 8 });
    let text = std::fs::read_to_string(check_file())
        .unwrap()
        .replace("seed = 7", "seed = 8");
    let other = campaign(&dir, &text);
    let line = error_of(
        &[
            "campaign",
            other.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        1,
    );
    assert_eq!(
        line,
        format!(
            "flexjoint: {} holds the results of campaign 'check' of 16 runs (flexjoint {v}), not of this campaign (campaign 'check' of 16 runs (flexjoint {v})): use another --out or remove the folder",
            out.display(),
            v = env!("CARGO_PKG_VERSION")
        )
    );
}

/// Starts the check campaign into `out` as a child process, waits until `runs` run files
/// exist, sends `signal`, waits for the end; returns the exit code.
fn interrupt(out: &Path, runs: usize, signal: &str, extra: &[&str]) -> Option<i32> {
    let mut child = Command::new(BIN)
        .args([
            "campaign",
            check_file().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(extra)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let count = || {
        std::fs::read_dir(out.join("runs"))
            .map(|d| {
                d.filter_map(Result::ok)
                    .filter(|e| !e.file_name().to_string_lossy().contains(".partial."))
                    .count()
            })
            .unwrap_or(0)
    };
    while count() < runs {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the campaign ended before {runs} runs were recorded"
        );
        assert!(started.elapsed() < Duration::from_secs(300), "no progress");
        std::thread::sleep(Duration::from_millis(5));
    }
    Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    child.wait().unwrap().code()
}

#[test]
fn a_campaign_killed_or_interrupted_resumes_to_the_same_table() {
    let (parquet, csv, _) = reference_table();
    for (signal, code) in [("-KILL", None), ("-INT", Some(130))] {
        let out = scratch(&format!("campaign-resume{signal}"));
        let ended = interrupt(&out, 3, signal, &[]);
        assert_eq!(ended, code, "{signal}");
        assert!(
            !out.join("check.parquet").exists(),
            "no table before every run is done"
        );
        let recorded = std::fs::read_dir(out.join("runs")).unwrap().count();
        let run = flexjoint(&[
            "campaign",
            check_file().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(run.code, 0, "{}", run.stderr);
        assert!(
            run.stdout.starts_with("campaign check: 16 runs, "),
            "{}",
            run.stdout
        );
        let skipped: usize = run.stdout["campaign check: 16 runs, ".len()..]
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(
            skipped >= 3 && skipped <= recorded,
            "{signal}: {}",
            run.stdout
        );
        assert!(
            bytes(out.join("check.parquet")) == *parquet,
            "{signal}: Parquet differs"
        );
        assert!(
            bytes(out.join("check.csv")) == *csv,
            "{signal}: CSV differs"
        );
    }
}

#[test]
fn the_slurm_scripts_run_every_shard_and_merge_them() {
    let dir = scratch("campaign-slurm");
    let run = flexjoint(&[
        "campaign",
        check_file().to_str().unwrap(),
        "--slurm",
        dir.to_str().unwrap(),
        "--tasks",
        "4",
        "--cpus-per-task",
        "3",
    ]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let array = std::fs::read_to_string(dir.join("campaign.sbatch")).unwrap();
    let file = check_file();
    for line in [
        "#SBATCH --array=0-3".to_string(),
        "#SBATCH --cpus-per-task=3".to_string(),
        "#SBATCH --requeue".to_string(),
        format!(
            "exec '{}' campaign '{}' --shard \"$SLURM_ARRAY_TASK_ID/4\" --out '{}'/shard-\"$SLURM_ARRAY_TASK_ID\"",
            dir.join("flexjoint").display(),
            file.display(),
            dir.display()
        ),
    ] {
        assert!(array.lines().any(|l| l == line), "missing {line}:\n{array}");
    }
    let merge = std::fs::read_to_string(dir.join("merge.sbatch")).unwrap();
    let shards: Vec<String> = (0..4)
        .map(|i| format!("'{}'", dir.join(format!("shard-{i}")).display()))
        .collect();
    let expected = format!(
        "exec '{}' merge {} --out '{}'",
        dir.join("flexjoint").display(),
        shards.join(" "),
        dir.join("merged").display()
    );
    assert!(
        merge.lines().any(|l| l == expected),
        "missing {expected}:\n{merge}"
    );
    // The copy is the binary that wrote the scripts.
    assert!(bytes(dir.join("flexjoint")) == bytes(PathBuf::from(BIN)));
    // Run as Slurm would, task by task, then merge: the unsharded table.
    for i in 0..4 {
        let status = Command::new("sh")
            .arg(dir.join("campaign.sbatch"))
            .env("SLURM_ARRAY_TASK_ID", i.to_string())
            .env("SLURM_CPUS_PER_TASK", "1")
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success(), "task {i}");
    }
    let status = Command::new("sh")
        .arg(dir.join("merge.sbatch"))
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let (parquet, _, _) = reference_table();
    assert!(bytes(dir.join("merged/check.parquet")) == *parquet);
}

#[test]
fn the_shipped_campaigns_load_with_their_stated_sizes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns");
    let robustness = Campaign::load(&root.join("robustness.toml"), &Registry::builtin()).unwrap();
    assert_eq!(robustness.runs().len(), 6 * 2 * (1 + 9 + 2));
    let mc = Campaign::load(&root.join("monte-carlo.toml"), &Registry::builtin()).unwrap();
    let runs = mc.runs();
    assert_eq!(runs.len(), 1008);
    assert!(runs.iter().all(|r| {
        let d = r.draw.as_ref().unwrap();
        d.link_errors.iter().all(|e| e.abs() <= 0.3)
    }));
}
