//! Diagnose a world: fly N flights of a campaign (seed S, standard or corner scenario) step by
//! step and report, beside the outcome, what the onboard software did and what was true at each
//! hole test: `cargo run --release -p aeroscrew-sim --example probe -- N SEED [CONFIG.toml] [corner] [verbose]`.
use aeroscrew_onboard::MissionState;
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::campaign::{Scenario, flight_spec};
use aeroscrew_sim::flight::Flight;
use aeroscrew_sim::wall::ScrewPhase;
use rayon::prelude::*;

#[derive(Default, Clone)]
struct Probe {
    outcome: String,
    reason: String,
    hole_tests: u32,
    failed: u32,
    false_starts: u32,
    tests_truly_in: u32,
    tests_on_plate_stuck: u32,
    rechecks: u32,
    rechecks_near_hole: u32,
    contact_losses: u32,
    search_time: f64,
    calib: String,
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: u64 = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(50);
    let seed: u64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let cfg = match a.get(3).filter(|p| p.ends_with(".toml")) {
        Some(p) => match SimConfig::from_file(std::path::Path::new(p)) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(2);
            }
        },
        None => SimConfig::default(),
    };
    let scenario = if a.iter().any(|s| s == "corner") {
        Scenario::Corner
    } else {
        Scenario::Standard
    };
    let verbose = a.iter().any(|s| s == "verbose");
    // The configuration was validated on loading; a flight refusing it is a bug worth a message.
    if let Err(r) = Flight::new(&flight_spec(&cfg, scenario, seed, 0)) {
        eprintln!(
            "error: the flight does not start: {}",
            r.reason.clone().unwrap_or_default()
        );
        std::process::exit(2);
    }
    let res: Vec<Probe> = (0..n)
        .into_par_iter()
        .map(|i| {
            let spec = flight_spec(&cfg, scenario, seed, i);
            let Ok(mut f) = Flight::new(&spec) else {
                return Probe::default();
            };
            let mut p = Probe::default();
            let mut last_rechecks = 0;
            let mut state = MissionState::TrajectoryTracking;
            let mut lines = Vec::new();
            while f.tick() {
                let s = f.state();
                let w = f.world();
                let r = f.autopilot().coverage().rechecks();
                if r != last_rechecks {
                    last_rechecks = r;
                    p.rechecks += 1;
                    let tip = w.wall.to_plate(&w.p_wt());
                    let hole = f.world().wall.hole_w();
                    let hp = w.wall.to_plate(&hole);
                    let d = ((tip.y - hp.y).powi(2) + (tip.z - hp.z).powi(2)).sqrt();
                    if d < 0.004 {
                        p.rechecks_near_hole += 1;
                    }
                }
                if s != state {
                    let in_hole = w.wall.in_hole || w.wall.phase == ScrewPhase::Threaded;
                    let tel = f.autopilot().telemetry();
                    if s == MissionState::HoleTest {
                        p.hole_tests += 1;
                        if in_hole {
                            p.tests_truly_in += 1;
                        } else {
                            p.tests_on_plate_stuck += 1;
                        }
                        if verbose {
                            let tip = w.wall.to_plate(&w.p_wt());
                            lines.push(format!(
                                "  t {:.1} hole test in_hole {} tip ({:.4},{:.4}) normal {:.2} f_lat_true ({:.2},{:.2}) f_est ({:.2},{:.2},{:.2})",
                                f.t(),
                                in_hole,
                                tip.y,
                                tip.z,
                                w.contact.normal,
                                w.contact.force_w.y,
                                w.contact.force_w.z,
                                tel.f_contact_w.x,
                                tel.f_contact_w.y,
                                tel.f_contact_w.z
                            ));
                        }
                    }
                    if state == MissionState::HoleTest && s != MissionState::Screwing {
                        p.failed += 1;
                    }
                    if s == MissionState::Screwing && !in_hole {
                        p.false_starts += 1;
                    }
                    if s == MissionState::Screwing && verbose {
                        let tip = w.wall.to_plate(&w.p_wt());
                        let hp = w.wall.to_plate(&w.wall.hole_w());
                        lines.push(format!(
                            "  screwing starts: misalignment {:.2} deg, tip off axis {:.2} mm, tilt cmd {:.2} deg, push {:.2} N (target {:.2})",
                            w.wall.misalignment().0.to_degrees(),
                            1e3 * ((tip.y - hp.y).powi(2) + (tip.z - hp.z).powi(2)).sqrt(),
                            f.autopilot().telemetry().hole_test_tilt.to_degrees(),
                            f.autopilot().telemetry().hole_test_push,
                            f.autopilot().calibration().hole_test_push_n,
                        ));
                    }
                    if s == MissionState::TrajectoryTracking
                        && matches!(state, MissionState::Contact | MissionState::SearchPattern)
                    {
                        p.contact_losses += 1;
                    }
                    if verbose {
                        lines.push(format!("  t {:.2} {:?} -> {:?}", f.t(), state, s));
                    }
                    state = s;
                }
            }
            let cal = format!("{:?}", f.autopilot().calibration());
            let r = f.result();
            p.outcome = r.outcome.as_str().into();
            p.reason = r.reason.clone().unwrap_or_default();
            p.search_time = r.search_time_s.unwrap_or(f64::NAN);
            p.calib = cal;
            if verbose {
                println!("flight {i} seed {} {} {} hole_offset {:?}", r.seed, p.outcome, p.reason, r.hole_offset_m);
                for l in lines {
                    println!("{l}");
                }
                println!("  calibration {}", p.calib);
            }
            p
        })
        .collect();
    let nf = res.len() as f64;
    let succ = res.iter().filter(|p| p.outcome == "success").count();
    let sum = |f: fn(&Probe) -> u32| res.iter().map(f).sum::<u32>();
    println!(
        "flights {} success {:.1} % hole_tests/fl {:.2} failed/fl {:.2} false_starts {} (flights {}) tests_truly_in {} on_plate {} rechecks/fl {:.2} near_hole {} contact_losses/fl {:.2}",
        res.len(),
        100.0 * succ as f64 / nf,
        sum(|p| p.hole_tests) as f64 / nf,
        sum(|p| p.failed) as f64 / nf,
        sum(|p| p.false_starts),
        res.iter().filter(|p| p.false_starts > 0).count(),
        sum(|p| p.tests_truly_in),
        sum(|p| p.tests_on_plate_stuck),
        sum(|p| p.rechecks) as f64 / nf,
        sum(|p| p.rechecks_near_hole),
        sum(|p| p.contact_losses) as f64 / nf,
    );
    let mut reasons = std::collections::BTreeMap::new();
    for p in &res {
        *reasons
            .entry(format!("{} {}", p.outcome, p.reason))
            .or_insert(0) += 1;
    }
    println!("{reasons:?}");
}
