//! Output files that are whole or say they are not: each is written under a partial name
//! (`run.partial.csv` for `run.csv`, the extension kept so that tools still open it) and
//! renamed to its own name once it is complete. A write that fails (a full disk) leaves
//! the partial file, readable up to the failure, and never a truncated file under the
//! name of a complete one.
//!
//! An existing file that is not a regular file (`/dev/null`, a FIFO) is written in place:
//! it cannot be renamed onto.

use std::path::{Path, PathBuf};

/// Where the file `path` is written until it is complete.
pub fn partial(path: &Path) -> PathBuf {
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
        return path.to_path_buf();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}.partial.{}", ext.to_string_lossy()),
        None => format!("{stem}.partial"),
    };
    path.with_file_name(name)
}

/// Gives the complete file written at `partial(path)` its own name.
pub fn commit(path: &Path) -> std::io::Result<()> {
    let partial = partial(path);
    if partial == path {
        return Ok(());
    }
    std::fs::rename(&partial, path)
}

/// Writes a whole file: under its partial name, then renamed.
pub fn write(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    std::fs::write(partial(path), contents)?;
    commit(path)
}
