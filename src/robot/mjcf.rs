//! MJCF for MuJoCo, generated from a robot description (the URDF and TOML are the one
//! source of truth; `flexjoint model mjcf` writes `models/<name>.xml` and
//! `models/<name>-complete.xml`, and a test fails when the checked-in files are stale).
//!
//! The first line of a generated file records the sha256 of what the generator wrote
//! below it; [`load`] generates the model again from the URDF and TOML as they are and
//! refuses the file if the hashes differ: the MJCF is stale, and a run on it would
//! report the difference as an engine error. Hand edits below the first line are kept.
//!
//! Both variants have the links as a chain of bodies on hinges, and per joint i a rotor on
//! its own hinge, a fixed tendon `rotor_i / r_i − link_i` with stiffness K_i and
//! springlength 0 (the spring: its length is q2 − q1), and a motor of gear 1/r_i on the
//! rotor hinge (so that the control is the link-side torque u). The rotor hinge angle is
//! the motor angle r_i q2,i; the rotor's inertia is J_i / r_i² about every axis.
//!
//! - [`Variant::Spong`]: every rotor hangs from the world, so that its only dynamics is
//!   J q̈2 = u − K (q2 − q1): MuJoCo's M = blockdiag(D, J), qfrc_bias = (C q̇ + g, 0).
//! - [`Variant::Complete`]: rotor i sits on link i − 1 at joint i with its mass, so that
//!   the inertial coupling the Spong model neglects (Nicosia & Tomei) is present.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use sha2::{Digest, Sha256};

use super::description::{Description, Shape, Visual};
use super::meshes;

/// Which MuJoCo model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// The Spong model exactly: rotors on world-fixed hinges.
    Spong,
    /// Rotor i carried by link i − 1, with mass and inertial coupling.
    Complete,
}

impl Variant {
    /// Both variants.
    pub const ALL: [Variant; 2] = [Variant::Spong, Variant::Complete];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Spong => "spong",
            Variant::Complete => "complete",
        }
    }
}

/// MuJoCo names of joint i's elements, from the URDF joint name.
pub struct Names {
    /// The link hinge (the URDF joint's name).
    pub link: String,
    /// The rotor hinge.
    pub rotor: String,
    /// The spring tendon.
    pub spring: String,
    /// The motor actuator.
    pub motor: String,
}

impl Names {
    /// The names used for the joint named `joint` in the URDF.
    pub fn of(joint: &str) -> Names {
        Names {
            link: joint.to_string(),
            rotor: format!("{joint}_rotor"),
            spring: format!("{joint}_spring"),
            motor: format!("{joint}_motor"),
        }
    }
}

/// Where the checked-in MJCF of a variant lives: beside the TOML, named after the robot.
pub fn path(description: &Description, variant: Variant) -> PathBuf {
    let dir = description
        .model_path
        .parent()
        .map(PathBuf::from)
        .unwrap_or_default();
    match variant {
        Variant::Spong => dir.join(format!("{}.xml", description.name)),
        Variant::Complete => dir.join(format!("{}-complete.xml", description.name)),
    }
}

/// Radius and length of the drawn rotors, m.
const ROTOR_RADIUS: f64 = 0.025;
const ROTOR_LENGTH: f64 = 0.03;

/// Why the MJCF of a run cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MjcfError {
    /// The file could not be read.
    #[error("cannot read {path}: {cause} (generate it with `{command}`)")]
    Read {
        /// The MJCF.
        path: PathBuf,
        /// What the operating system said.
        cause: std::io::Error,
        /// The command that writes it.
        command: String,
    },
    /// The file does not start with the hash line of a generated MJCF.
    #[error(
        "{path} has no hash line of `flexjoint model mjcf` first: generate it with `{command}` (edits below that line are kept)"
    )]
    NotGenerated {
        /// The MJCF.
        path: PathBuf,
        /// The command that writes it.
        command: String,
    },
    /// The file was generated from other sources than the model files as they are.
    #[error(
        "{path} is stale: {model} or {urdf} changed since it was generated; regenerate it with `{command}`"
    )]
    Stale {
        /// The MJCF.
        path: PathBuf,
        /// The model TOML.
        model: PathBuf,
        /// The URDF.
        urdf: PathBuf,
        /// The command that regenerates it.
        command: String,
    },
}

/// The first line of a generated MJCF, before the hash.
const HASH_PREFIX: &str = "<!-- flexjoint model mjcf, sha256 of the lines below as generated: ";

/// The MJCF text of a variant: the hash line, then the model.
pub fn generate(d: &Description, variant: Variant) -> String {
    let body = model(d, variant);
    format!("{HASH_PREFIX}{} -->\n{body}", hash(&body))
}

fn hash(text: &str) -> String {
    Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The MJCF of a variant as MuJoCo should load it, with the path it is known by: the
/// file beside the TOML if it was generated from the model files as they are, or the
/// generated text itself for the built-in arm.
pub fn load(d: &Description, variant: Variant) -> Result<(PathBuf, String), MjcfError> {
    let path = path(d, variant);
    if d.embedded {
        return Ok((path, generate(d, variant)));
    }
    let command = format!("flexjoint model mjcf --model {}", d.model_path.display());
    let text = std::fs::read_to_string(&path).map_err(|cause| MjcfError::Read {
        path: path.clone(),
        cause,
        command: command.clone(),
    })?;
    let recorded = text
        .lines()
        .next()
        .and_then(|l| l.strip_prefix(HASH_PREFIX))
        .and_then(|l| l.strip_suffix(" -->"));
    let Some(recorded) = recorded else {
        return Err(MjcfError::NotGenerated { path, command });
    };
    if recorded != hash(&model(d, variant)) {
        return Err(MjcfError::Stale {
            path,
            model: d.model_path.clone(),
            urdf: d.urdf_path.clone(),
            command,
        });
    }
    Ok((path, text))
}

/// The model lines of the MJCF of a variant.
fn model(d: &Description, variant: Variant) -> String {
    let mut x = String::new();
    let w = &mut x;
    let _ = writeln!(
        w,
        "<!-- Generated by `flexjoint model mjcf` from {} and {}: edit those, not this file. -->",
        file_name(&d.model_path),
        file_name(&d.urdf_path)
    );
    let _ = writeln!(
        w,
        "<!-- Variant '{}': {} -->",
        variant.name(),
        match variant {
            Variant::Spong => "the Spong model exactly (rotors on world-fixed hinges)",
            Variant::Complete => "rotor i carried by link i-1 with its mass (the complete model)",
        }
    );
    let _ = writeln!(w, "<mujoco model=\"{}-{}\">", d.name, variant.name());
    let _ = writeln!(
        w,
        "  <compiler angle=\"radian\" inertiafromgeom=\"false\" autolimits=\"true\"/>"
    );
    let _ = writeln!(
        w,
        "  <!-- flexjoint sets the timestep and gravity (plane of motion) of each run. -->"
    );
    let _ = writeln!(
        w,
        "  <option timestep=\"0.001\" integrator=\"RK4\" gravity=\"0 0 -9.81\"/>"
    );
    let _ = writeln!(w, "  <default>");
    let _ = writeln!(
        w,
        "    <joint type=\"hinge\" damping=\"0\" armature=\"0\" frictionloss=\"0\"/>"
    );
    let _ = writeln!(w, "    <geom contype=\"0\" conaffinity=\"0\"/>");
    let _ = writeln!(w, "  </default>");
    let _ = writeln!(
        w,
        "  <visual><global azimuth=\"120\" elevation=\"-35\"/></visual>"
    );
    let assets = Assets::of(d);
    if !assets.files.is_empty() {
        let _ = writeln!(w, "  <asset>");
        for (k, (file, scale)) in assets.files.iter().enumerate() {
            let _ = writeln!(
                w,
                "    <mesh name=\"mesh{k}\" file=\"{}\" scale=\"{} {} {}\"/>",
                file.display(),
                scale[0],
                scale[1],
                scale[2]
            );
        }
        let _ = writeln!(w, "  </asset>");
    }
    let _ = writeln!(w, "  <worldbody>");
    let _ = writeln!(
        w,
        "    <light pos=\"0 0 2\" dir=\"0 0 -1\" directional=\"true\"/>"
    );
    let _ = writeln!(
        w,
        "    <geom name=\"floor\" type=\"plane\" size=\"1 1 0.01\" pos=\"0 0 -0.2\" rgba=\"0.9 0.9 0.92 1\"/>"
    );
    for (k, v) in d.mujoco_base_visuals.iter().enumerate() {
        geom(w, 2, &format!("base_visual{k}"), v, &assets);
    }
    match variant {
        Variant::Spong => {
            // The rotors hang from the world, drawn below the arm under each joint at q = 0.
            let mut pose = Isometry3::identity();
            for (i, link) in d.links.iter().enumerate() {
                pose *= link.origin();
                let at = pose.translation.vector
                    - Vector3::new(0.0, 0.0, 0.06 + ROTOR_LENGTH * i as f64);
                rotor(
                    w,
                    2,
                    d,
                    i,
                    &Isometry3::from_parts(at.into(), pose.rotation),
                    &assets,
                );
            }
        }
        // Rotor 1 sits on the fixed base: the same as in the Spong model.
        Variant::Complete => rotor(w, 2, d, 0, &d.links[0].origin(), &assets),
    }
    link_body(w, d, variant, 0, &assets);
    let _ = writeln!(w, "  </worldbody>");
    let _ = writeln!(w, "  <tendon>");
    for (i, link) in d.links.iter().enumerate() {
        let n = Names::of(&link.joint);
        let _ = writeln!(
            w,
            "    <fixed name=\"{}\" stiffness=\"{}\" springlength=\"0\">",
            n.spring, d.stiffness[i]
        );
        let _ = writeln!(
            w,
            "      <joint joint=\"{}\" coef=\"{}\"/>",
            n.rotor,
            1.0 / d.gear_ratio[i]
        );
        let _ = writeln!(w, "      <joint joint=\"{}\" coef=\"-1\"/>", n.link);
        let _ = writeln!(w, "    </fixed>");
    }
    let _ = writeln!(w, "  </tendon>");
    let _ = writeln!(w, "  <actuator>");
    for (i, link) in d.links.iter().enumerate() {
        let n = Names::of(&link.joint);
        let _ = writeln!(
            w,
            "    <motor name=\"{}\" joint=\"{}\" gear=\"{}\"/>",
            n.motor,
            n.rotor,
            1.0 / d.gear_ratio[i]
        );
    }
    let _ = writeln!(w, "  </actuator>");
    let _ = writeln!(w, "</mujoco>");
    x
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn indent(level: usize) -> String {
    "  ".repeat(level)
}

fn pose_attributes(pose: &Isometry3<f64>) -> String {
    let p = pose.translation.vector;
    let q = pose.rotation;
    format!(
        "pos=\"{} {} {}\" quat=\"{} {} {} {}\"",
        p.x, p.y, p.z, q.w, q.i, q.j, q.k
    )
}

fn vector(v: &Vector3<f64>) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

/// Link i's body, its visuals, the rotor of joint i + 1 it carries in the complete model,
/// and the rest of the chain inside it.
fn link_body(w: &mut String, d: &Description, variant: Variant, i: usize, assets: &Assets) {
    let link = &d.links[i];
    let level = 2 + i;
    let pad = indent(level);
    let frame = link.origin();
    let _ = writeln!(
        w,
        "{pad}<body name=\"{}\" {}>",
        link.name,
        pose_attributes(&frame)
    );
    // The limits are carried but enforced only under `--effect joint-limits`.
    let range = d.limits[i].map_or(String::new(), |[lower, upper]| {
        format!(" range=\"{lower} {upper}\" limited=\"false\"")
    });
    let _ = writeln!(
        w,
        "{pad}  <joint name=\"{}\" axis=\"{}\"{range}/>",
        Names::of(&link.joint).link,
        vector(&link.axis)
    );
    let m = &link.inertia;
    let _ = writeln!(
        w,
        "{pad}  <inertial pos=\"{}\" mass=\"{}\" fullinertia=\"{} {} {} {} {} {}\"/>",
        vector(&link.com),
        link.mass,
        m[(0, 0)],
        m[(1, 1)],
        m[(2, 2)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 2)]
    );
    for (k, v) in d.mujoco_visuals[i].iter().enumerate() {
        geom(w, level + 1, &format!("{}_visual{k}", link.name), v, assets);
    }
    if i + 1 < d.links.len() {
        if variant == Variant::Complete {
            rotor(w, level + 1, d, i + 1, &d.links[i + 1].origin(), assets);
        }
        link_body(w, d, variant, i + 1, assets);
    }
    let _ = writeln!(w, "{pad}</body>");
}

/// Rotor i: a body with inertia J_i / r_i² about every axis, centred on its hinge, which
/// is joint i's axis in `frame`.
fn rotor(
    w: &mut String,
    level: usize,
    d: &Description,
    i: usize,
    frame: &Isometry3<f64>,
    assets: &Assets,
) {
    let pad = indent(level);
    let link = &d.links[i];
    let names = Names::of(&link.joint);
    let inertia = d.rotor_inertia[i] / (d.gear_ratio[i] * d.gear_ratio[i]);
    let _ = writeln!(
        w,
        "{pad}<body name=\"{}\" {}>",
        names.rotor,
        pose_attributes(frame)
    );
    let _ = writeln!(
        w,
        "{pad}  <joint name=\"{}\" axis=\"{}\"/>",
        names.rotor,
        vector(&link.axis)
    );
    let _ = writeln!(
        w,
        "{pad}  <inertial pos=\"0 0 0\" mass=\"{}\" diaginertia=\"{inertia} {inertia} {inertia}\"/>",
        d.rotor_mass[i]
    );
    // Drawn as a drum along the hinge axis, with a stripe that shows its angle.
    let along = UnitQuaternion::rotation_between(&Vector3::z(), &link.axis)
        .unwrap_or_else(UnitQuaternion::identity);
    let drum = Visual {
        origin: Isometry3::from_parts(Vector3::zeros().into(), along),
        shape: Shape::Cylinder {
            radius: ROTOR_RADIUS,
            length: ROTOR_LENGTH,
        },
        rgba: [0.25, 0.25, 0.28, 1.0],
    };
    geom(
        w,
        level + 1,
        &format!("{}_drum", names.rotor),
        &drum,
        assets,
    );
    let stripe_at = along * Vector3::new(ROTOR_RADIUS * 0.6, 0.0, 0.0);
    let stripe = Visual {
        origin: Isometry3::from_parts(stripe_at.into(), along),
        shape: Shape::Box([ROTOR_RADIUS * 0.8, 0.006, ROTOR_LENGTH * 1.05]),
        rgba: [0.95, 0.8, 0.1, 1.0],
    };
    geom(
        w,
        level + 1,
        &format!("{}_stripe", names.rotor),
        &stripe,
        assets,
    );
    let _ = writeln!(w, "{pad}</body>");
}

/// The mesh files of the MJCF, each with its scale, named `mesh<k>` in this order; files
/// are named relative to the MJCF's folder.
struct Assets {
    files: Vec<(PathBuf, [f64; 3])>,
    dir: PathBuf,
}

impl Assets {
    fn of(d: &Description) -> Assets {
        let dir = path(d, Variant::Spong)
            .parent()
            .map(PathBuf::from)
            .unwrap_or_default();
        let dir = if dir.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            dir
        };
        let mut files = Vec::new();
        for v in d
            .mujoco_base_visuals
            .iter()
            .chain(d.mujoco_visuals.iter().flatten())
        {
            if let Shape::Mesh { file, scale, .. } = &v.shape {
                let entry = (meshes::relative_to(file, &dir), *scale);
                if !files.contains(&entry) {
                    files.push(entry);
                }
            }
        }
        Assets { files, dir }
    }

    /// The asset name of a mesh visual's file.
    fn name(&self, file: &Path, scale: &[f64; 3]) -> String {
        let entry = (meshes::relative_to(file, &self.dir), *scale);
        let k = self
            .files
            .iter()
            .position(|f| *f == entry)
            .unwrap_or_default();
        format!("mesh{k}")
    }
}

fn geom(w: &mut String, level: usize, name: &str, v: &Visual, assets: &Assets) {
    let (kind, size) = match &v.shape {
        Shape::Box([x, y, z]) => (
            "box",
            format!("size=\"{} {} {}\"", x / 2.0, y / 2.0, z / 2.0),
        ),
        Shape::Cylinder { radius, length } => {
            ("cylinder", format!("size=\"{} {}\"", radius, length / 2.0))
        }
        Shape::Sphere(radius) => ("sphere", format!("size=\"{radius}\"")),
        Shape::Mesh { file, scale, .. } => {
            ("mesh", format!("mesh=\"{}\"", assets.name(file, scale)))
        }
    };
    let [r, g, b, a] = v.rgba;
    let _ = writeln!(
        w,
        "{}<geom name=\"{name}\" type=\"{kind}\" {size} {} rgba=\"{r} {g} {b} {a}\"/>",
        indent(level),
        pose_attributes(&v.origin)
    );
}
