//! The cost of the simulator's physics step (`World::sense` and `World::physics`), robust to a
//! shared machine: the least over several repeats of the same deterministic stretch.
//!
//! ```sh
//! cargo run --release --example physics_times -- [REPEATS] [bench|mission]
//! ```
//!
//! Two stretches, each replayed open loop under the rotor and servo commands the onboard software
//! gave when it was flown closed loop (the replay is deterministic: the same commands give the
//! same steps):
//! - `bench`: the stretch of `cargo bench --bench step`'s `physics_step` group (1000 steps of the
//!   star's search, 1 s in, seed 1, hole at (0.025, 0)), with the default rotor vibration and
//!   without it;
//! - `mission`: every physics step of `aeroscrew fly --seed 1`'s mission (the default world).
//!
//! Each stretch is replayed `REPEATS` times (default 200 for the bench's, 10 for the mission)
//! from a clone of its starting world; the least time of a replay over the repeats, divided by its
//! steps, is printed (a replay the scheduler interrupted is timed again in the next), with the
//! median beside it. Prints one JSON object.

#[path = "../benches/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Instant;

use aeroscrew_onboard::ServoCommand;
use aeroscrew_onboard::control::allocation::ROTORS;
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::flight::drawn_hole;
use aeroscrew_sim::world::World;

/// Least and median ns per step of `repeats` replays of `cmds` from `start`.
fn time(start: &World, cmds: &[([f64; ROTORS], ServoCommand)], repeats: usize) -> (f64, f64) {
    let mut per_step: Vec<f64> = (0..repeats)
        .map(|_| {
            let mut w = start.clone();
            let t0 = Instant::now();
            for (rotor, servo) in cmds {
                black_box(w.sense());
                w.physics(black_box(rotor), servo);
            }
            let ns = t0.elapsed().as_nanos() as f64;
            black_box(&w);
            ns / cmds.len() as f64
        })
        .collect();
    per_step.sort_by(f64::total_cmp);
    (per_step[0], per_step[repeats / 2])
}

fn main() {
    let repeats: usize = std::env::args()
        .nth(1)
        .map_or(200, |s| s.parse().expect("REPEATS: an integer"));
    let only = std::env::args().nth(2);
    let (bench, whole) = match only.as_deref() {
        None => (true, true),
        Some("bench") => (true, false),
        Some("mission") => (false, true),
        Some(s) => panic!("{s}: bench or mission"),
    };

    // The bench's stretch, as `benches/step.rs` builds it.
    let mut cfg = SimConfig::default();
    cfg.search.pattern = aeroscrew_onboard::mission::search::PatternKind::Star;
    cfg.imu.vibration_accel = 2.0;
    let rec = common::mid_search_in(&cfg, [0.025, 0.0], 1.0, 1.0);
    let servo = ServoCommand::default();
    let cmds: Vec<_> = rec.rotor_cmds.iter().map(|c| (*c, servo)).collect();
    let mut quiet = rec.flight.world.clone();
    quiet.imu_mut().vibration = None;
    let (bench_min, bench_median) = if bench {
        time(&rec.flight.world, &cmds, repeats)
    } else {
        (f64::NAN, f64::NAN)
    };
    let (quiet_min, quiet_median) = if bench {
        time(&quiet, &cmds, repeats)
    } else {
        (f64::NAN, f64::NAN)
    };

    // The whole default mission of seed 1, closed loop, its commands recorded.
    let cfg = SimConfig::default();
    let hole = drawn_hole(&cfg, 1);
    let mut flight = common::Flight::new(&cfg, 1, hole);
    let start = flight.world.clone();
    let mut mission = Vec::new();
    flight.fly_to_end(|f, _| mission.push((f.rotor_cmd, f.servo_cmd)));
    let (mission_min, mission_median) = if whole {
        time(&start, &mission, (repeats / 20).max(3))
    } else {
        (f64::NAN, f64::NAN)
    };
    println!(
        "{}",
        serde_json::json!({
            "bench_ns_per_step": {"min": bench_min, "median": bench_median},
            "bench_no_vibration_ns_per_step": {"min": quiet_min, "median": quiet_median},
            "mission_steps": mission.len(),
            "mission_ns_per_step": {"min": mission_min, "median": mission_median},
            "repeats": repeats,
        })
    );
}
