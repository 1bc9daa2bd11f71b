//! The in-flight calibration on whole flights (issue 20, section 4): in two worlds that differ
//! only in the plate's friction, and in two that differ only in the IMU's noise, what the
//! onboard software measures follows the truth and the thresholds it sets move with it.
//!
//! Each flight searches for 20 s for a hole that lies beyond its prior (0.07 m from the expected
//! position: the search is to slide, not to find it) and ends on the search time limit; the
//! hole is placed away from where the tip goes, never onto it. Seeds 1-3, not chosen.

use aeroscrew_onboard::calibration::Calibration;
use aeroscrew_sim::flight::fly;
use aeroscrew_sim::{FlightSpec, SimConfig};

fn measured(cfg: &SimConfig, seed: u64) -> Calibration {
    let mut c = cfg.clone();
    c.mission.search_time_limit_s = 20.0;
    let r = fly(&FlightSpec {
        config: c,
        seed,
        hole: Some([0.07, 0.0]),
        start: None,
        record: false,
    });
    r.calibration.expect("the calibration reports")
}

fn with_friction(mu_k: f64) -> SimConfig {
    let mut c = SimConfig::default();
    let ratio = c.wall.mu_static / c.wall.mu_kinetic;
    c.wall.mu_kinetic = mu_k;
    c.wall.mu_static = mu_k * ratio;
    c
}

/// The kinetic friction is measured within 25 % of the plate's (the sliding tip's lateral
/// force over its normal force, both estimated through the model error), the stiction at least
/// the kinetic friction, and the hole test's push, the leash and the fling follow them.
#[test]
fn the_friction_measured_in_flight_follows_the_plate() {
    for seed in 1..=3 {
        let low = measured(&with_friction(0.15), seed);
        let high = measured(&with_friction(0.33), seed);
        for (c, mu) in [(&low, 0.15), (&high, 0.33)] {
            let mk = c.mu_kinetic.expect("mu_k measured in 20 s of sliding");
            assert!(
                (mk - mu).abs() < 0.25 * mu,
                "seed {seed}: mu_k {mk} on a {mu} plate"
            );
            assert!(c.mu_static.expect("break-aways measured") >= mk);
            let b = c.fling_m.expect("the fling, with mu_k");
            assert!((b - mk * 3e-4 * 10.63).abs() < 1e-5, "seed {seed}: {b}");
        }
        assert!(high.hole_test_push_n > low.hole_test_push_n, "seed {seed}");
        assert!(high.leash_m >= low.leash_m, "seed {seed}");
        assert!(
            high.fling_to_play.unwrap() > 1.5 * low.fling_to_play.unwrap(),
            "seed {seed}: {high:?} {low:?}"
        );
    }
}

/// Six times the accelerometer noise: the hover's force spread across the vertical and the
/// sliding normal force's spread grow, and the contact threshold and the near-miss drop set from them rise.
#[test]
fn the_noise_measured_in_flight_follows_the_imu() {
    for seed in 1..=3 {
        let quiet = measured(&SimConfig::default(), seed);
        let mut noisy = SimConfig::default();
        noisy.imu.accel_noise *= 6.0;
        let noisy = measured(&noisy, seed);
        let s = |c: &Calibration| c.hover_force_sigma_n.expect("hover measured");
        let (q, n) = (s(&quiet), s(&noisy));
        // Along the wall normal (x) and the plate (y); vertically (z) the spread in hover is
        // mostly the thrust's own (rotor lag, model error in the thrust), 0.2 N in both worlds.
        for k in 0..2 {
            assert!(
                n[k] > 1.2 * q[k],
                "seed {seed}: axis {k}: {n:?} against {q:?}"
            );
        }
        let slide = |c: &Calibration| c.sliding_force_sigma_n.expect("sliding measured");
        assert!(slide(&noisy) > 1.2 * slide(&quiet), "seed {seed}");
        assert!(
            noisy.near_miss_drop_n > quiet.near_miss_drop_n,
            "seed {seed}"
        );
        assert!(
            noisy.contact_threshold >= quiet.contact_threshold,
            "seed {seed}"
        );
    }
}
