//! What every command needs to build its flights from the command line: the configuration
//! (file, `--expected`, `--no-coupling`), the hole, the fault, and the exit code of a refused
//! input. Below `fly`, `campaign` and `figures`, which import it and not each other.

use crate::args::ScenarioArgs;
use aeroscrew_onboard::mission::HolePrior;
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::config::ConfigError;
use aeroscrew_sim::setup;
use std::process::ExitCode;

/// Exit code of a refused input.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Build the configuration from the scenario options; errors are printed, exit code 2. The
/// checks are the sim crate's `setup`, shared with the Python package so both refuse alike.
/// `--randomize FILE`'s entries join the configuration's `[randomize]` table (this file's
/// distribution where both name a parameter); `--prior` and `--hole-dist` replace
/// `[search.prior]` and `[world] hole_dist`.
pub fn load_config(s: &ScenarioArgs) -> Result<SimConfig, ExitCode> {
    let mut cfg = match &s.config {
        Some(path) => SimConfig::from_file(path).map_err(report)?,
        None => SimConfig::default(),
    };
    if let Some(p) = s.prior {
        // The shape from the flag; the position error stays the configuration's.
        cfg.search.prior = HolePrior {
            position_sigma: cfg.search.prior.position_sigma,
            ..p
        };
    }
    if let Some(d) = s.hole_dist {
        cfg.world.hole_dist = Some(d);
    }
    let mut cfg = setup::configure(cfg, s.expected, s.no_coupling).map_err(report)?;
    if let Some(path) = &s.randomize {
        let r = SimConfig::randomize_from_file(path).map_err(report)?;
        cfg.randomize = cfg.randomize.merged(&r);
        // Its errors name the file.
        cfg.check(&path.display().to_string()).map_err(report)?;
    }
    Ok(cfg)
}

/// Refuse (exit code 2) a campaign whose flight `i` of `flights` would draw a world that cannot
/// be flown, before any flies: the ranges' ends are checked when the configuration is read, and
/// this checks each flight's own draw (cheap: no flight is flown).
pub fn check_draws(
    cfg: &SimConfig,
    seeds: impl Iterator<Item = (u64, u64)>,
) -> Result<(), ExitCode> {
    if cfg.randomize.is_empty() {
        return Ok(());
    }
    for (i, seed) in seeds {
        if let Err(e) = cfg.randomize.draw(cfg, seed) {
            eprintln!(
                "error: flight {i} (seed {seed}) draws a world that cannot be flown: {e}; narrow the [randomize] ranges"
            );
            return Err(ExitCode::from(EXIT_BAD_INPUT));
        }
    }
    Ok(())
}

fn report(e: ConfigError) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(EXIT_BAD_INPUT)
}

/// One flight as `fly` and `vehicle` are told it: the configuration, the true hole checked
/// against the plate, and the fault by name; errors are printed, exit code 2.
pub fn load_flight(
    s: &ScenarioArgs,
    hole: Option<[f64; 2]>,
) -> Result<(SimConfig, Option<&'static aeroscrew_sim::faults::Fault>), ExitCode> {
    let cfg = load_config(s)?;
    check_hole(&cfg, hole)?;
    Ok((cfg, fault_of(s)?))
}

/// Check a hole given on the command line lies on the plate.
fn check_hole(cfg: &SimConfig, hole: Option<[f64; 2]>) -> Result<(), ExitCode> {
    setup::check_hole(cfg, hole).map_err(report)
}

/// The fault named by `--fault`, if any; an unknown name is refused (exit code 2).
pub fn fault_of(
    s: &ScenarioArgs,
) -> Result<Option<&'static aeroscrew_sim::faults::Fault>, ExitCode> {
    match &s.fault {
        None => Ok(None),
        Some(name) => setup::fault(name).map(Some).map_err(|e| {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_BAD_INPUT)
        }),
    }
}
