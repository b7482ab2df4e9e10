//! `flexjoint`: the command line with the built-in laws.

use std::process::ExitCode;

fn main() -> ExitCode {
    flexjoint::cli::main(&flexjoint::control::Registry::builtin())
}
