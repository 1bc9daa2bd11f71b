//! Fixtures shared by the flight tests.
#![allow(dead_code)]

use aeroscrew_onboard::MissionState;
use aeroscrew_sim::flight::{FlightLog, LogSample};
use aeroscrew_sim::world::World;
use aeroscrew_sim::{FlightResult, FlightSpec, SimConfig, fly};

/// Fly the default configuration with the hole at `hole` from where the vehicle truly puts its
/// tip when it believes it at the expected hole, recording the log. The TCP's calibration error
/// (model error, up to 2 mm) shifts the whole pattern on the plate: a hole placed on a ray of the
/// pattern in the model's frame would lie up to 2 mm off it, beyond the 1 mm capture, and the test
/// would be about the draw, not about the chain.
pub fn fly_hole(hole: [f64; 2], seed: u64) -> FlightResult {
    let config = SimConfig::default();
    fly(&FlightSpec {
        hole: Some(at_true_tip(&config, seed, hole)),
        config,
        seed,
        start: None,
        record: true,
    })
}

/// The plate position of a hole `hole` from the expected one in the model's frame: shifted by
/// seed `seed`'s TCP calibration error, so that a hole at the expected position is where the
/// vehicle truly puts its tip when it believes it there.
pub fn at_true_tip(config: &SimConfig, seed: u64, hole: [f64; 2]) -> [f64; 2] {
    let e = World::new(config, seed, hole, [0.0, 0.0])
        .model_error
        .tcp_offset_m;
    [hole[0] + e[1], hole[1] + e[2]]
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
