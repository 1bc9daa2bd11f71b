//! `aeroscrew`: fly the simulated aerial screwing mission, run campaigns, draw the paper's figures.

mod args;
mod campaign;
mod figures;
mod fly;
mod mcap_log;
mod output;
mod scenario;
mod signals;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = match args::Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match cli.command.unwrap_or_default() {
        args::Command::Fly(a) => fly::run(&a),
        args::Command::Campaign(a) => campaign::run_cmd(&a),
        args::Command::Figures(a) => figures::run_cmd(&a),
    }
}
