//! What every command needs to build its flights from the command line: the configuration
//! (file, `--expected`, `--no-coupling`), the hole, the fault, and the exit code of a refused
//! input. Below `fly`, `campaign` and `figures`, which import it and not each other.

use crate::args::ScenarioArgs;
use aeroscrew_onboard::ParamError;
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::config::ConfigError;
use std::process::ExitCode;

/// Exit code of a refused input.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Build the configuration from the scenario options; errors are printed, exit code 2.
pub fn load_config(s: &ScenarioArgs) -> Result<SimConfig, ExitCode> {
    let mut cfg = match &s.config {
        Some(path) => SimConfig::from_file(path).map_err(report)?,
        None => SimConfig::default(),
    };
    if let Some(e) = s.expected {
        cfg.mission.expected_hole = e;
    }
    if s.no_coupling {
        cfg.onboard.coupling.0 = false;
    }
    cfg.validate().map_err(|error| {
        report(ConfigError::Invalid {
            file: "<command line>".into(),
            error,
        })
    })?;
    Ok(cfg)
}

fn report(e: ConfigError) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(EXIT_BAD_INPUT)
}

/// Check a hole given on the command line lies on the plate.
pub fn check_hole(cfg: &SimConfig, hole: Option<[f64; 2]>) -> Result<(), ExitCode> {
    if let Some(h) = hole {
        let lim = cfg.wall.plate_half_size - cfg.wall.tip_radius;
        if h[0].abs() > lim || h[1].abs() > lim {
            return Err(report(ConfigError::Invalid {
                file: "<command line>".into(),
                error: ParamError {
                    field: "--hole",
                    allowed: "a point on the plate where the tip fits, |y|, |z| <= plate half size - tip radius (0.0915 m by default)",
                },
            }));
        }
    }
    Ok(())
}

/// The fault named by `--fault`, if any; an unknown name is refused (exit code 2).
pub fn fault_of(
    s: &ScenarioArgs,
) -> Result<Option<&'static aeroscrew_sim::faults::Fault>, ExitCode> {
    match &s.fault {
        None => Ok(None),
        Some(name) => aeroscrew_sim::faults::by_name(name)
            .map(Some)
            .ok_or_else(|| {
                eprintln!(
                    "error: `--fault {name}` is not a fault of the catalogue; allowed: {}",
                    aeroscrew_sim::faults::names().join(", ")
                );
                ExitCode::from(EXIT_BAD_INPUT)
            }),
    }
}
