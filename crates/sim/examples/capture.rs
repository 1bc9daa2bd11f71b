//! The swath the whole vehicle catches the hole in, against the wall-only swath of the coverage
//! bound (`aeroscrew_sim::bound`):
//!
//! `cargo run --release -p aeroscrew-sim --example capture -- [FLIGHTS] [CONFIG.toml]`
//!
//! For each reference speed and each offset of the hole from the true tip's track, FLIGHTS seeds
//! (default 20) fly one straight pass over the hole in closed loop
//! ([`aeroscrew_sim::bound::closed_loop_crossing`]); the table gives the fraction caught, the
//! tip's measured speed, the closed-loop half-width (the largest offset caught in at least half
//! the flights) and the coverage rate `2 w v` it allows, beside the wall-only half-width at the
//! tip's measured speed.
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::bound::{closed_loop_crossing, half_width};
use rayon::prelude::*;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: u64 = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let cfg = match a.get(2) {
        Some(p) => match SimConfig::from_file(std::path::Path::new(p)) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(2);
            }
        },
        None => SimConfig::default(),
    };
    let speeds = [0.015, 0.02, 0.025, 0.03, 0.035];
    let offsets: Vec<f64> = (0..=10).map(|k| 1e-4 * k as f64).collect();
    let push = cfg.mission.search_contact_force;
    println!(
        "push {push} N, {n} flights per cell; caught fraction by offset of the hole from the tip's track (mm)"
    );
    print!("{:>8} {:>9}", "v cm/s", "tip cm/s");
    for d in &offsets {
        print!(" {:>4.1}", d * 1e3);
    }
    println!(
        " {:>9} {:>10} {:>10} {:>11}",
        "w mm", "2wv mm2/s", "wall w mm", "wall 2wv"
    );
    for v in speeds {
        let rows: Vec<Vec<(bool, f64)>> = offsets
            .iter()
            .map(|&d| {
                (1..=n)
                    .into_par_iter()
                    .filter_map(|seed| closed_loop_crossing(&cfg, seed, v, d))
                    .map(|c| (c.caught, c.tip_speed_m_s))
                    .collect()
            })
            .collect();
        let mut speeds_seen: Vec<f64> = rows.iter().flatten().map(|r| r.1).collect();
        speeds_seen.sort_by(f64::total_cmp);
        let tip = speeds_seen
            .get(speeds_seen.len() / 2)
            .copied()
            .unwrap_or(f64::NAN);
        print!("{:>8.1} {:>9.2}", v * 100.0, tip * 100.0);
        let mut w = 0.0;
        for (d, r) in offsets.iter().zip(&rows) {
            let f = r.iter().filter(|c| c.0).count() as f64 / r.len().max(1) as f64;
            if f >= 0.5 {
                w = *d;
            }
            print!(" {f:>4.2}");
        }
        let wall = half_width(&cfg, cfg.vehicle.mass, push, tip);
        println!(
            " {:>9.2} {:>10.1} {:>10.2} {:>11.1}",
            w * 1e3,
            2.0 * w * tip * 1e6,
            wall * 1e3,
            2.0 * wall * tip * 1e6
        );
    }
}
