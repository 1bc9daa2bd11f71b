//! Fixtures shared by the flight tests.
#![allow(dead_code)]

use aeroscrew_onboard::MissionState;
use aeroscrew_sim::flight::{FlightLog, LogSample};
use aeroscrew_sim::{FlightResult, FlightSpec, SimConfig, fly};

/// Fly the default configuration with the hole at `hole` on the plate from the expected position
/// (where the mission believes the hole is; the vehicle's TCP calibration error and the plate's
/// pose error put its tip elsewhere, as they would on a real vehicle), recording the log.
pub fn fly_hole(hole: [f64; 2], seed: u64) -> FlightResult {
    fly(&FlightSpec {
        hole: Some(hole),
        config: SimConfig::default(),
        seed,
        start: None,
        record: true,
    })
}

/// Samples of the log in one state.
pub fn in_state(log: &FlightLog, s: MissionState) -> Vec<&LogSample> {
    log.samples.iter().filter(|x| x.state == s).collect()
}

/// Mean and standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt();
    (m, s)
}
