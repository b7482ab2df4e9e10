//! # flexjoint
//!
//! A validation harness for tracking controllers of flexible-joint robots: the five
//! globally stable laws of Brogliato, Ortega & Lozano (Automatica 31(7), 1995) and the
//! rigid Slotine–Li baseline, run on the analytic Spong model and on MuJoCo.
//!
//! ## Data flow
//!
//! ```text
//! models/*.toml + *.urdf ─▶ robot::Description ─▶ robot::FlexibleJointRobot<N> (model)
//!                                                        │
//!   reference::Reference ──▶ control::Controller ──u──▶ engine (analytic | rigid | mujoco)
//!                                   ▲                        │
//!                                   └──── state (+ effects) ◀┘
//!                                                            │
//!              experiment::Recorder ◀── one sample per control period ──▶ metrics, CSV, MCAP
//! ```
//!
//! ## Conventions
//!
//! SI units throughout: rad, rad/s, N·m, kg·m², s. Vectors have one entry per joint,
//! joints counted from the base. The names follow the paper: q1 link angles, q2 motor
//! angles, q1d the reference, q̃ = q − q_d, s1, s2, q2d, u_R. Equation numbers in the
//! docs are the paper's.
//!
//! The number of joints `N` is a const generic, so that the inner loops run on stack
//! vectors; [`experiment::dispatch`] picks it from a loaded description (1 to 7 joints).
#![warn(missing_docs)]

pub mod cli;
pub mod control;
pub mod effects;
pub mod engine;
pub mod experiment;
pub mod log;
pub mod output;
pub mod reference;
pub mod report;
pub mod robot;
pub mod scalar;
pub mod study;
