//! The contact loop and the detectors, from simulated flights (not hand-made numbers).

mod common;

use aeroscrew_onboard::MissionState;
use aeroscrew_onboard::mission::SetDownPhase;
use aeroscrew_sim::truth::Uncertainty;
use aeroscrew_sim::{FlightSpec, SimConfig, fly};
use common::{fly_hole, in_state, mean_std};

/// The search pushes with the paper's `contact_force` until the hole detector's depth veto is
/// armed (the wall learnt over `hole.wall_min_travel` of sliding, after `hole.wall_valid_s`),
/// then with `search_contact_force`, and never returns to the lower push while it slides.
#[test]
fn the_search_pushes_harder_only_once_the_wall_is_learnt() {
    let cfg = SimConfig::default();
    let (f_contact, f_search) = (cfg.mission.contact_force, cfg.mission.search_contact_force);
    assert!(f_search > f_contact);
    let r = fly_hole([0.08, -0.08], 3);
    let log = r.log.as_ref().unwrap();
    let search = in_state(log, MissionState::SearchPattern);
    assert_eq!(search[0].onboard.f_des, Some(f_contact));
    let k = search
        .iter()
        .position(|s| s.onboard.f_des == Some(f_search))
        .expect("the search never pushed with search_contact_force");
    let t0 = search[0].onboard.t;
    assert!(
        search[k].onboard.t - t0 >= cfg.hole.wall_valid_s,
        "switched after {} s",
        search[k].onboard.t - t0
    );
    // The estimated tip has slid the travel by then.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for s in &search[..=k] {
        let p = [s.onboard.p_ht.y, s.onboard.p_ht.z];
        for i in 0..2 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    let travel = (hi[0] - lo[0]).hypot(hi[1] - lo[1]);
    assert!(
        travel >= cfg.hole.wall_min_travel,
        "switched after {travel} m of travel"
    );
    // And it keeps the firmer push: every later search period pushes with it.
    assert!(
        search[k..]
            .iter()
            .all(|s| s.onboard.f_des == Some(f_search)),
        "the push fell back during the search"
    );
}

/// Admittance filter plus force controller (Eqs. 11-12): while the tip slides along the search
/// pattern the true contact force holds the search's setpoint (`mission.search_contact_force`,
/// 4.5 N) away from the set-downs after a near miss, and the contact is never lost (the loop of `shared/notes/contact-loop.md` bounced off
/// the wall with the printed feed-forward).
#[test]
fn contact_force_settles_to_the_search_push_and_contact_holds_during_search() {
    let f_des = SimConfig::default().mission.search_contact_force;
    // A hole far outside the pattern: the whole 120 s search slides on the plate.
    let r = fly_hole([0.08, -0.08], 3);
    let log = r.log.as_ref().unwrap();
    let search = in_state(log, MissionState::SearchPattern);
    assert!(search.len() > 20_000, "search samples: {}", search.len());
    // Settled: from 1 s after the search pushes with its own force (once the depth veto is
    // armed), and 1 s after any set-down after a near miss (which lifts the tip on purpose).
    let mut settled_since = f64::INFINITY;
    let mut f = Vec::new();
    for s in &search {
        let t = s.onboard.t;
        let pushing = s.onboard.f_des == Some(f_des) && s.onboard.set_down == SetDownPhase::Idle;
        if !pushing {
            settled_since = f64::INFINITY;
        } else if settled_since == f64::INFINITY {
            settled_since = t;
        }
        if t >= settled_since + 1.0 {
            f.push(s.truth.normal_force);
        }
    }
    assert!(f.len() > 15_000, "settled samples: {}", f.len());
    let (mean, std) = mean_std(&f);
    assert!(
        (mean - f_des).abs() < 0.2,
        "mean contact force {mean} against {f_des}"
    );
    assert!(std < 0.3, "contact force std {std}");
    let touching = f.iter().filter(|&&x| x > 0.0).count() as f64 / f.len() as f64;
    assert!(touching > 0.999, "in contact {touching}");
    assert!(
        !r.transitions.iter().any(|t| t.reason == "contact_lost"),
        "contact lost: {:?}",
        r.transitions
    );
}

/// Wrench estimator (Eqs. 9-10), K = 10 I: a constant external force and torque applied in the
/// simulator are estimated to within 5 % after 1 s. (A cable-tug-sized wrench: the gyro noise
/// alone, 3 mrad/s through Theta and K_tau, puts ~5 mN m of noise on each torque sample.) The
/// flight's model error (a weight and thrust bias of ~1-2 N, torque biases from the centre of
/// mass and the rotor tilts) is in the estimate too, as it would be on a real vehicle; the onboard
/// software learns it in free flight. So the applied wrench is the estimate with it less the
/// estimate of the same vehicle (same seed) without it, and, with the model error off, the
/// estimate itself.
#[test]
fn constant_external_wrench_is_estimated_within_five_percent_after_one_second() {
    let estimate = |wrench: bool, uncertainty: Uncertainty| {
        let mut config = SimConfig {
            uncertainty,
            ..SimConfig::default()
        };
        if wrench {
            config.faults.wind = [3.0, -2.0, 2.5];
            config.faults.torque = [0.3, -0.2, 0.25];
        }
        config.sim.body_drag = 0.0;
        config.sim.time_limit_s = 1.2;
        // The estimator's accuracy on a quiet IMU: the rotor vibration of the default world
        // (2.0 m/s^2 RMS) puts about 20 mN m on a torque sample at this instant (torque z:
        // 0.229 against 0.25 N m), noise that the 5 % bound is not about; the calibration
        // measures it in flight (`hover_force_sigma_n`).
        config.imu.vibration_accel = 0.0;
        let r = fly(&FlightSpec {
            config,
            seed: 5,
            hole: Some([0.0, 0.0]),
            start: None,
            record: true,
        });
        let log = r.log.unwrap();
        let s = log.samples.iter().find(|s| s.onboard.t >= 1.0).unwrap();
        (s.onboard.f_ext_w, s.onboard.tau_ext_b)
    };
    let f_true = nalgebra::Vector3::new(3.0, -2.0, 2.5);
    // The torque is applied in B; the vehicle is within a fraction of a degree of level.
    let tau_true = nalgebra::Vector3::new(0.3, -0.2, 0.25);
    let (f_on, tau_on) = estimate(true, Uncertainty::default());
    let (f_off, tau_off) = estimate(false, Uncertainty::default());
    let (f_exact, tau_exact) = estimate(true, Uncertainty::none());
    // Exact model: force and torque within 5 %.
    for k in 0..3 {
        assert!(
            (f_exact[k] - f_true[k]).abs() <= 0.05 * f_true[k].abs(),
            "force {k}: {} vs {}",
            f_exact[k],
            f_true[k]
        );
        assert!(
            (tau_exact[k] - tau_true[k]).abs() <= 0.05 * tau_true[k].abs(),
            "torque {k}: {} vs {}",
            tau_exact[k],
            tau_true[k]
        );
    }
    // With the model error the bias learnt in free flight is not all of it: the rotor speeds that
    // answer the wrench go through each rotor's own thrust coefficient (+-5 %), so the estimate of
    // the change is off by that much of the rotors' work. Measured on this seed: force within 4 %,
    // torque within 0.08 N m (the 0.2 N m pitch torque read as 0.14; each group of errors alone:
    // thrust coefficients 0.06 N m, centre of mass 0.006, the others below 0.02).
    let (df, dtau) = (f_on - f_off, tau_on - tau_off);
    for k in 0..3 {
        assert!(
            (df[k] - f_true[k]).abs() <= 0.05 * f_true[k].abs(),
            "force {k} with model error: {} vs {}",
            df[k],
            f_true[k]
        );
        assert!(
            (dtau[k] - tau_true[k]).abs() <= 0.1,
            "torque {k} with model error: {} vs {}",
            dtau[k],
            tau_true[k]
        );
    }
    // The model error is really there: the estimate without any applied wrench is not zero.
    assert!(f_off.norm() > 0.1, "model-error bias {f_off:?}");
}

/// Contact detection (14)-(18): below the threshold in free flight, above it in contact.
/// Hole detection (19)-(21): above the threshold once the tip has sat in the hole, below it
/// while the tip slides on the plate.
#[test]
fn detectors_separate_free_flight_contact_sliding_and_hole() {
    let r = fly_hole([0.0135, 0.0135], 1);
    let log = r.log.as_ref().unwrap();
    let thr = SimConfig::default().contact.threshold;
    let free: Vec<_> = log
        .samples
        .iter()
        .filter(|s| s.state == MissionState::TrajectoryTracking && s.truth.p_tcp_plate.x > 0.02)
        .collect();
    assert!(free.len() > 500);
    assert!(
        free.iter().all(|s| s.onboard.contact.confidence < thr),
        "contact confidence above threshold in free flight"
    );
    let touching: Vec<_> = log
        .samples
        .iter()
        .filter(|s| {
            matches!(s.state, MissionState::SearchPattern | MissionState::Contact)
                && s.truth.normal_force > 1.0
        })
        .collect();
    let frac = touching
        .iter()
        .filter(|s| s.onboard.contact.confidence > thr)
        .count() as f64
        / touching.len() as f64;
    assert!(
        frac > 0.99,
        "contact confidence above threshold in {frac} of contact samples"
    );

    let hthr = SimConfig::default().hole.threshold;
    let test: Vec<_> = log
        .samples
        .iter()
        .filter(|s| s.state == MissionState::HoleTest)
        .collect();
    assert!(!test.is_empty() && test.iter().all(|s| s.truth.in_hole));
    // Once its window has filled: a hole found by a set-down after a near miss
    // (`mission::setdown`, which decides by the tip's depth) starts the test with the detector's
    // window empty, as the set-down held it.
    let t0 = test[0].onboard.t;
    let in_hole: Vec<_> = test
        .iter()
        .filter(|s| s.onboard.t - t0 >= s.onboard.calibration.hole_window_s)
        .collect();
    assert!(in_hole.len() > 100);
    let frac = in_hole
        .iter()
        .filter(|s| s.onboard.hole.confidence > hthr)
        .count() as f64
        / in_hole.len() as f64;
    assert!(
        frac > 0.95,
        "hole confidence above threshold in {frac} of the hole test"
    );
    let sliding: Vec<_> = log
        .samples
        .iter()
        .filter(|s| s.state == MissionState::SearchPattern && !s.truth.in_hole)
        .collect();
    let frac = sliding
        .iter()
        .filter(|s| s.onboard.hole.confidence < hthr)
        .count() as f64
        / sliding.len() as f64;
    assert!(
        frac > 0.9,
        "hole confidence below threshold in {frac} of sliding samples"
    );
}
