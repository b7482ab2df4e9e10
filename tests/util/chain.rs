//! A generated family of spatial test chains of 1 to 7 revolute joints (URDF + TOML),
//! for the property tests of the recursive kernels and the cost-against-n benchmarks.
//! Shared by tests/ and benches/ (`#[path]`): one generator for both.
//!
//! Joint i turns about z for odd i and y for even i, as on 7-DOF arms such as the KUKA
//! iiwa, with rotated, offset joint frames and full inertia tensors (products of
//! inertia), so that no term of the dynamics vanishes by symmetry. Not a real robot.

use std::fmt::Write;
use std::path::{Path, PathBuf};

/// Writes `chain<n>.urdf` and `chain<n>.toml` into `dir`; returns the TOML's path.
pub fn write_chain(dir: &Path, n: usize) -> PathBuf {
    std::fs::create_dir_all(dir).expect("the chain folder can be made");
    let mut urdf =
        format!("<?xml version=\"1.0\"?>\n<robot name=\"chain{n}\">\n  <link name=\"link0\"/>\n");
    let mut toml = format!("name = \"chain{n}\"\nurdf = \"chain{n}.urdf\"\n");
    for i in 1..=n {
        let f = i as f64;
        let axis = if i % 2 == 1 { "0 0 1" } else { "0 1 0" };
        let mass = 2.5 - 0.25 * f;
        let s = mass / 2.0;
        let length = 0.3 - 0.02 * f;
        write!(
            urdf,
            r#"  <joint name="j{i}" type="revolute">
    <origin xyz="{x:.3} {y:.3} {z:.3}" rpy="{r:.3} {p:.3} {w:.3}"/>
    <parent link="link{prev}"/>
    <child link="link{i}"/>
    <axis xyz="{axis}"/>
    <limit lower="-2.9" upper="2.9" effort="100" velocity="2"/>
  </joint>
  <link name="link{i}">
    <inertial>
      <origin xyz="{cx:.3} {cy:.3} {cz:.3}" rpy="0 0 0"/>
      <mass value="{mass}"/>
      <inertia ixx="{ixx:.5}" ixy="{ixy:.5}" ixz="{ixz:.5}" iyy="{iyy:.5}" iyz="{iyz:.5}" izz="{izz:.5}"/>
    </inertial>
    <visual>
      <origin xyz="0 0 {half:.3}" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="{length:.3}"/></geometry>
    </visual>
  </link>
"#,
            prev = i - 1,
            x = 0.01 * f,
            y = if i % 2 == 0 { 0.02 } else { -0.015 },
            z = if i == 1 { 0.1 } else { 0.3 - 0.02 * (f - 1.0) },
            r = 0.1 * (f - 0.5).sin(),
            p = -0.05 * f.cos(),
            w = 0.2 + 0.05 * f,
            cx = 0.015,
            cy = -0.01 * f.cos(),
            cz = 0.5 * length,
            ixx = 0.02 * s,
            ixy = 0.002 * s,
            ixz = -0.001 * s,
            iyy = 0.025 * s,
            iyz = 0.0015 * s,
            izz = 0.01 * s,
            half = 0.5 * length,
        )
        .unwrap();
        write!(
            toml,
            "\n[[joints]]\nname = \"j{i}\"\nrotor_inertia = {j}\nstiffness = {k}\n",
            j = 0.02 / f,
            k = 2000.0 - 200.0 * f,
        )
        .unwrap();
    }
    urdf.push_str("</robot>\n");
    let stiffness: Vec<String> = (1..=n)
        .map(|i| format!("{}", 2000.0 - 200.0 * i as f64))
        .collect();
    let soft: Vec<String> = (1..=n)
        .map(|i| format!("{}", 100.0 - 10.0 * i as f64))
        .collect();
    write!(
        toml,
        "\n[[stiffness_sets]]\nname = \"soft\"\nstiffness = [{}]\n\n[[stiffness_sets]]\nname = \"stiff\"\nstiffness = [{}]\n",
        soft.join(", "),
        stiffness.join(", ")
    )
    .unwrap();
    // Written under a temporary name and renamed, so that tests running in parallel
    // never read a half-written file.
    let write = |name: String, text: String| {
        let partial = dir.join(format!("{name}.{:?}.partial", std::thread::current().id()));
        std::fs::write(&partial, text).expect("the chain file is written");
        std::fs::rename(&partial, dir.join(&name)).expect("the chain file is renamed");
    };
    write(format!("chain{n}.urdf"), urdf);
    write(format!("chain{n}.toml"), toml);
    dir.join(format!("chain{n}.toml"))
}
