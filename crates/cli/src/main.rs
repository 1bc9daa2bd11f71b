//! `aeroscrew`: fly the simulated aerial screwing mission, run campaigns, draw the paper's figures.

mod args;
mod campaign;
mod config_ref;
mod figures;
mod fly;
mod interrupt;
mod mcap_log;
mod output;
mod px4_cmds;
mod robustness;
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
    // A bare `aeroscrew` is `aeroscrew fly` with fly's defaults (seed 1).
    let command = cli.command.unwrap_or_default();
    // Commands whose output is text for a reader or a pipe end quietly when it goes away.
    match &command {
        args::Command::Fly(_)
        | args::Command::Campaign(_)
        | args::Command::Figures(_)
        | args::Command::Merge(_)
        | args::Command::Robustness(_)
        | args::Command::Config(_) => {
            interrupt::default_sigpipe();
        }
        // The runtime and the stand-in handle their own signals (servo torque off first).
        args::Command::Px4(_) | args::Command::Vehicle(_) => {}
    }
    match command {
        args::Command::Fly(a) => fly::run(&a),
        args::Command::Campaign(a) => campaign::run_cmd(&a),
        args::Command::Figures(a) => figures::run_cmd(&a),
        args::Command::Merge(a) => campaign::merge_cmd(&a),
        args::Command::Robustness(a) => robustness::run_cmd(&a),
        args::Command::Px4(a) => px4_cmds::run_px4(&a),
        args::Command::Vehicle(a) => px4_cmds::run_vehicle(&a),
        args::Command::Config(a) => config_ref::run(&a),
    }
}
