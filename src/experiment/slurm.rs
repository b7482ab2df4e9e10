//! Campaigns beyond one machine: a Slurm job array, one array task per shard, and a
//! merge job that runs when every task has succeeded.
//!
//! [`write()`] puts into the Slurm folder a copy of the running `flexjoint` binary (so that
//! every task runs the program that wrote the script, even if the build changes before
//! the tasks start), `campaign.sbatch` (the array) and `merge.sbatch`. The campaign file
//! and the model files are named by absolute path; a model that changes before a task
//! runs changes that task's run ids, and the merge then refuses the shards as results
//! of different campaigns. Each task writes `shard-<i>/`, resumable like any campaign
//! folder: a task requeued after a lost node skips the runs it already recorded.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The resources of each array task.
#[derive(Clone, Debug, PartialEq)]
pub struct Resources {
    /// Array tasks (= shards).
    pub tasks: usize,
    /// CPUs per task: the task's rayon threads.
    pub cpus_per_task: usize,
    /// Memory per task, Slurm syntax (`2G`).
    pub memory: String,
    /// Wall-time limit per task, Slurm syntax (`1:00:00`).
    pub time: String,
    /// Partition, or the cluster's default.
    pub partition: Option<String>,
}

/// Why the Slurm files could not be written or submitted.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SlurmError {
    /// A file could not be written or copied.
    #[error("cannot write {path}: {cause}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        cause: std::io::Error,
    },
    /// sbatch could not be run or refused the script.
    #[error("sbatch {script}: {message}")]
    Submit {
        /// The script.
        script: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// The files [`write()`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Scripts {
    /// The job array.
    pub array: PathBuf,
    /// The merge job.
    pub merge: PathBuf,
    /// Where the merged table will be.
    pub merged: PathBuf,
}

/// Single-quotes a path for sh.
fn quoted(path: &Path) -> String {
    format!("'{}'", path.display().to_string().replace('\'', r"'\''"))
}

fn absolute(path: &Path) -> PathBuf {
    std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf())
}

/// Writes the binary's copy, the array script and the merge script of `campaign_file`
/// (named `name`) into `dir`.
pub fn write(
    campaign_file: &Path,
    name: &str,
    dir: &Path,
    resources: &Resources,
) -> Result<Scripts, SlurmError> {
    let write_error = |path: &Path| {
        let path = path.to_path_buf();
        move |cause| SlurmError::Write { path, cause }
    };
    let dir = absolute(dir);
    std::fs::create_dir_all(dir.join("logs")).map_err(write_error(&dir))?;
    let binary = dir.join("flexjoint");
    let running = std::env::current_exe().map_err(write_error(&binary))?;
    if absolute(&running) != binary {
        std::fs::copy(&running, crate::output::partial(&binary)).map_err(write_error(&binary))?;
        crate::output::commit(&binary).map_err(write_error(&binary))?;
    }
    let file = absolute(campaign_file);
    let n = resources.tasks;
    let partition = resources
        .partition
        .as_ref()
        .map(|p| format!("#SBATCH --partition={p}\n"))
        .unwrap_or_default();
    let logs = dir.join("logs");
    let array = format!(
        "#!/bin/sh\n\
         #SBATCH --job-name=flexjoint-{name}\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task={cpus}\n\
         #SBATCH --mem={memory}\n\
         #SBATCH --time={time}\n\
         #SBATCH --requeue\n\
         {partition}\
         #SBATCH --output={logs}/%x-%A_%a.out\n\
         # Written by flexjoint {version}: campaign {file}, {n} shards, one per array task.\n\
         # A task that is requeued (a lost node) resumes its shard folder.\n\
         set -eu\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-1}}\"\n\
         exec {binary} campaign {file_q} --shard \"$SLURM_ARRAY_TASK_ID/{n}\" --out {dir_q}/shard-\"$SLURM_ARRAY_TASK_ID\"\n",
        last = n - 1,
        cpus = resources.cpus_per_task,
        memory = resources.memory,
        time = resources.time,
        logs = logs.display(),
        version = super::matrix::VERSION,
        file = file.display(),
        binary = quoted(&binary),
        file_q = quoted(&file),
        dir_q = quoted(&dir),
    );
    let shards: Vec<String> = (0..n)
        .map(|i| quoted(&dir.join(format!("shard-{i}"))))
        .collect();
    let merged = dir.join("merged");
    let merge = format!(
        "#!/bin/sh\n\
         #SBATCH --job-name=flexjoint-{name}-merge\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --time=0:30:00\n\
         {partition}\
         #SBATCH --output={logs}/%x-%j.out\n\
         # Written by flexjoint {version}: gathers the {n} shards into the campaign's table.\n\
         set -eu\n\
         exec {binary} merge {shards} --out {merged}\n",
        logs = logs.display(),
        version = super::matrix::VERSION,
        binary = quoted(&binary),
        shards = shards.join(" "),
        merged = quoted(&merged),
    );
    let scripts = Scripts {
        array: dir.join("campaign.sbatch"),
        merge: dir.join("merge.sbatch"),
        merged,
    };
    for (path, text) in [(&scripts.array, &array), (&scripts.merge, &merge)] {
        crate::output::write(path, text.as_bytes()).map_err(write_error(path))?;
    }
    Ok(scripts)
}

/// Submits the array, then the merge job to run once every array task succeeded;
/// returns their job ids.
pub fn submit(scripts: &Scripts) -> Result<(String, String), SlurmError> {
    let array = sbatch(&scripts.array, &[])?;
    let merge = sbatch(&scripts.merge, &[format!("--dependency=afterok:{array}")])?;
    Ok((array, merge))
}

fn sbatch(script: &Path, options: &[String]) -> Result<String, SlurmError> {
    let failed = |message: String| SlurmError::Submit {
        script: script.to_path_buf(),
        message,
    };
    let output = Command::new("sbatch")
        .arg("--parsable")
        .args(options)
        .arg(script)
        .output()
        .map_err(|e| failed(format!("cannot run sbatch: {e}")))?;
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        return Err(failed(
            stderr.split_whitespace().collect::<Vec<_>>().join(" "),
        ));
    }
    // `--parsable` prints "jobid" or "jobid;cluster".
    let stdout = String::from_utf8_lossy(&output.stdout);
    let id = stdout.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() {
        return Err(failed("printed no job id".into()));
    }
    Ok(id)
}
