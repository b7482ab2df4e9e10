//! `flexjoint`: parse the command line, run, map errors to one line and an exit code.

mod cli;

use std::process::ExitCode;

use clap::Parser;
use clap::error::ErrorKind;

fn main() -> ExitCode {
    let cli = match cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            cli::say(&format!("flexjoint: {}", one_line(&e.to_string())));
            return ExitCode::from(2);
        }
    };
    match cli::execute(cli) {
        Ok(code) => code,
        Err(e) => {
            cli::say(&format!("flexjoint: {e:#}"));
            ExitCode::FAILURE
        }
    }
}

/// clap's usage errors on one line, without the "error:" prefix and the help hint.
fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
        .map(|l| l.strip_prefix("error: ").unwrap_or(l))
        .collect::<Vec<_>>()
        .join(" ")
}
