//! Mesh files of a URDF: where a `<mesh filename>` URI points on this machine, and
//! whether the file there is one the harness can hand on.
//!
//! `package://NAME/PATH` is looked up, in order, in the directories of the search path
//! (`--package-path`, then the entries of `ROS_PACKAGE_PATH`), each of which may hold the
//! package folder `NAME` or be that folder itself, and then in the URDF's folder and its
//! parents (a URDF inside its own package finds its meshes without any setting).
//! `file://` URIs are absolute paths; other URIs are relative to the URDF's folder.
//!
//! MuJoCo 3.17 reads STL and OBJ meshes (and MSH) but not COLLADA; Foxglove's 3D panel
//! reads STL, OBJ and DAE. [`MeshFormat::mujoco_reads`] says which a generated MJCF may
//! name.

use std::path::{Path, PathBuf};

/// The environment variable of the ROS convention: directories separated by ':'.
pub const ROS_PACKAGE_PATH: &str = "ROS_PACKAGE_PATH";

/// A mesh file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MeshFormat {
    /// STL, binary or ASCII.
    Stl,
    /// Wavefront OBJ.
    Obj,
    /// COLLADA.
    Dae,
}

impl MeshFormat {
    /// Whether MuJoCo 3.17 loads it.
    pub fn mujoco_reads(self) -> bool {
        matches!(self, MeshFormat::Stl | MeshFormat::Obj)
    }

    /// The media type Foxglove's ModelPrimitive expects.
    pub fn media_type(self) -> &'static str {
        match self {
            MeshFormat::Stl => "model/stl",
            MeshFormat::Obj => "model/obj",
            MeshFormat::Dae => "model/vnd.collada+xml",
        }
    }

    /// Whether the format carries its own colours (drawn as they are, not recoloured).
    pub fn has_materials(self) -> bool {
        self == MeshFormat::Dae
    }
}

/// The directories where `package://` URIs are looked up before the URDF's folder.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PackagePath {
    dirs: Vec<PathBuf>,
}

impl PackagePath {
    /// The given directories, then those of `ROS_PACKAGE_PATH`.
    pub fn new(dirs: &[PathBuf]) -> PackagePath {
        let mut all = dirs.to_vec();
        if let Some(env) = std::env::var_os(ROS_PACKAGE_PATH) {
            all.extend(std::env::split_paths(&env).filter(|p| !p.as_os_str().is_empty()));
        }
        PackagePath { dirs: all }
    }

    /// Only the given directories (no environment): what tests use.
    pub fn only(dirs: &[PathBuf]) -> PackagePath {
        PackagePath {
            dirs: dirs.to_vec(),
        }
    }

    /// The file `uri` names for a URDF in `urdf_dir`, or why there is none (a phrase that
    /// follows the URI in a warning).
    pub fn resolve(&self, uri: &str, urdf_dir: &Path) -> Result<PathBuf, String> {
        if let Some(rest) = uri.strip_prefix("package://") {
            let Some((name, inside)) = rest.split_once('/') else {
                return Err("names no file inside its package".into());
            };
            let beside = std::fs::canonicalize(urdf_dir).unwrap_or_else(|_| urdf_dir.into());
            let candidates = self
                .dirs
                .iter()
                .map(PathBuf::as_path)
                .chain(beside.ancestors());
            for dir in candidates {
                let mut tries = vec![dir.join(name).join(inside)];
                if dir.file_name().is_some_and(|n| n == name) {
                    tries.push(dir.join(inside));
                }
                if let Some(found) = tries.into_iter().find(|p| p.is_file()) {
                    return Ok(found);
                }
            }
            let searched: Vec<String> = self.dirs.iter().map(|d| d.display().to_string()).collect();
            return Err(format!(
                "is not found in the package path ({}) nor above the URDF",
                if searched.is_empty() {
                    "empty".to_string()
                } else {
                    searched.join(":")
                }
            ));
        }
        let path = match uri.strip_prefix("file://") {
            Some(absolute) => PathBuf::from(absolute),
            None if uri.contains("://") => {
                return Err("has a URI scheme other than package:// and file://".into());
            }
            None => urdf_dir.join(uri),
        };
        if path.is_file() {
            Ok(path)
        } else {
            Err(format!("is not found at {}", path.display()))
        }
    }
}

/// The format of the mesh file at `path` after a look at its contents, or why it cannot
/// be used (a phrase that follows the URI in a warning). A file that MuJoCo or Foxglove
/// would refuse must be caught here: a bad mesh in an MJCF stops the model from loading.
pub fn check(path: &Path) -> Result<MeshFormat, String> {
    let extension = path
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    let format = match extension.as_str() {
        "stl" => MeshFormat::Stl,
        "obj" => MeshFormat::Obj,
        "dae" => MeshFormat::Dae,
        _ => return Err("is not an STL, OBJ or DAE file".into()),
    };
    let bytes = std::fs::read(path).map_err(|e| format!("cannot be read ({e})"))?;
    let text = || String::from_utf8_lossy(&bytes[..bytes.len().min(4096)]).into_owned();
    let valid = match format {
        // Binary STL: an 80-byte header, a triangle count, 50 bytes per triangle.
        MeshFormat::Stl => {
            let binary = bytes.len() >= 84 && {
                let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]);
                bytes.len() as u64 == 84 + 50 * u64::from(count) && count > 0
            };
            binary || (bytes.starts_with(b"solid") && text().contains("facet"))
        }
        MeshFormat::Obj => String::from_utf8_lossy(&bytes)
            .lines()
            .any(|l| l.starts_with("v ")),
        MeshFormat::Dae => text().contains("<COLLADA"),
    };
    if valid {
        Ok(format)
    } else {
        Err(format!("is not a valid {extension} file"))
    }
}

/// `path` relative to the folder `dir` when both can be resolved (`..` where needed),
/// else `path` as it is: generated files name meshes relative to themselves, so that the
/// repository can move.
pub fn relative_to(path: &Path, dir: &Path) -> PathBuf {
    let (Ok(path_abs), Ok(dir_abs)) = (std::fs::canonicalize(path), std::fs::canonicalize(dir))
    else {
        return path.into();
    };
    let a: Vec<_> = path_abs.components().collect();
    let b: Vec<_> = dir_abs.components().collect();
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return path_abs;
    }
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &a[common..] {
        out.push(c);
    }
    out
}
