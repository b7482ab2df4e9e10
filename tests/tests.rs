//! The regression tests of flexjoint: one binary, modules by theme.

mod util;

mod adaptive;
mod cli;
mod convergence;
mod defects;
mod integrators;
mod jets;
mod kernels;
mod model;
#[cfg(feature = "mujoco")]
mod mujoco;
mod paper;
mod recording;
mod reference;
mod studies;
mod theorems;
