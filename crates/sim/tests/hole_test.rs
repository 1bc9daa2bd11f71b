//! The hole test against friction (issue 20, sections 2 and 4): a tip held on bare plate by the
//! friction of a mu_k 0.4 plate fails the default (friction-proof) hole test, where the paper's
//! 2 deg test is fooled; a tip in the hole passes it, at 0.5 mm and at 1.5 mm clearance.
//!
//! The tests command the search from outside (`Autopilot::set_search_velocity`, the interface a
//! learned policy uses) and ask for the hole test (`Autopilot::request_hole_test`), so that the
//! hole test is tested alone, not the search or the hole detector. Where the tip must be in the
//! hole, the test's operator steers it there reading the simulator's truth (the onboard software
//! does not see it): the hole stays where the world put it.

use aeroscrew_onboard::MissionState;
use aeroscrew_onboard::mission::HoleTestKind;
use aeroscrew_sim::flight::Flight;
use aeroscrew_sim::wall::ScrewPhase;
use aeroscrew_sim::{FlightSpec, SimConfig};

/// What a hole test did.
#[derive(Debug)]
struct TestRun {
    /// The state the hole test ended in and why.
    end: Option<(MissionState, String)>,
    /// Whether the tip was truly in the hole when the test started.
    in_hole_at_start: bool,
    /// The calibration's push the test had to reach, N.
    push_n: f64,
}

fn in_hole(f: &Flight) -> bool {
    let w = &f.world().wall;
    w.in_hole || w.phase == ScrewPhase::Threaded
}

/// Tip and hole in plate coordinates (y, z), m.
fn tip_and_hole(f: &Flight) -> ([f64; 2], [f64; 2]) {
    let w = f.world();
    let tip = w.wall.to_plate(&w.p_wt());
    let hole = w.wall.to_plate(&w.wall.hole_w());
    ([tip.y, tip.z], [hole.y, hole.z])
}

/// Fly until the first hole test ends. In Search Pattern, `operator` gives the search velocity
/// (H, m/s) at each control period from the time in the search and the flight, or `None` to ask
/// for the hole test now.
fn first_hole_test(
    config: SimConfig,
    seed: u64,
    hole: [f64; 2],
    operator: impl Fn(f64, &Flight) -> Option<[f64; 2]>,
) -> TestRun {
    let mut f = Flight::new(&FlightSpec {
        config,
        seed,
        hole: Some(hole),
        start: None,
        record: false,
    })
    .expect("a valid configuration");
    let mut t_search = None;
    let mut started = None;
    while f.tick() {
        if !f.control_due() {
            continue;
        }
        let state = f.state();
        match (state, started) {
            (MissionState::SearchPattern, None) => {
                let t0 = *t_search.get_or_insert(f.t());
                match operator(f.t() - t0, &f) {
                    Some(v) => f.autopilot_mut().set_search_velocity(Some(v)),
                    None => f.autopilot_mut().request_hole_test(),
                }
            }
            (MissionState::HoleTest, None) => {
                started = Some((in_hole(&f), f.autopilot().calibration().hole_test_push_n));
            }
            (s, Some((in_hole_at_start, push_n))) if s != MissionState::HoleTest => {
                let reason = f
                    .transitions()
                    .last()
                    .map(|t| t.reason.to_string())
                    .unwrap_or_default();
                return TestRun {
                    end: Some((s, reason)),
                    in_hole_at_start,
                    push_n,
                };
            }
            _ => {}
        }
        assert!(f.t() < 200.0, "no hole test ended within 200 s");
    }
    panic!("the flight ended before a hole test: {:?}", f.transitions());
}

/// A plate of mu_k 0.4 (mu_s 0.48, the default world's ratio of 1.2).
fn sticky() -> SimConfig {
    let mut c = SimConfig::default();
    c.wall.mu_kinetic = 0.4;
    c.wall.mu_static = 0.48;
    c
}

/// Slide 3 s at 2.5 cm/s along y (the calibration measures the friction), hold still for 2 s
/// (the tip sticks), then ask for the hole test.
fn slide_then_hold(t: f64, _: &Flight) -> Option<[f64; 2]> {
    if t < 3.0 {
        Some([0.025, 0.0])
    } else if t < 5.0 {
        Some([0.0, 0.0])
    } else {
        None
    }
}

/// Seeds 1-3: the first three, not chosen; the hole is 5 cm from the expected position, beyond
/// any of these motions.
#[test]
fn a_tip_held_on_bare_plate_by_friction_fails_the_hole_test() {
    for seed in 1..=3 {
        let r = first_hole_test(sticky(), seed, [0.05, 0.05], slide_then_hold);
        assert!(!r.in_hole_at_start);
        let (to, why) = r.end.expect("the test ended");
        assert_eq!(to, MissionState::SearchPattern, "seed {seed}: {why}");
        assert!(
            why == "hole_test_failed" || why == "hole_test_timeout",
            "seed {seed}: {why}"
        );
        // It was asked to push with more than the plate's stiction (mu_s 0.48 at 2 N), and no
        // more than 1.5 x the largest stiction the push is sized for (`mu_static_max`, 0.7):
        // the rotor vibration of the default world reads the break-away peaks high.
        assert!(
            r.push_n > 0.48 * 2.0 && r.push_n <= 1.5 * 0.7 * 2.0 + 1e-9,
            "seed {seed}: push {} N",
            r.push_n
        );
    }
    // Without any sliding before it (nothing measured yet: the stiction assumed for an unknown
    // plate, mu_s 0.5), the same.
    let r = first_hole_test(sticky(), 1, [0.05, 0.05], |t, _| {
        (t < 2.0).then_some([0.0, 0.0])
    });
    assert_eq!(
        r.end.as_ref().map(|e| e.0),
        Some(MissionState::SearchPattern)
    );
    assert!((r.push_n - 1.5 * 0.5 * 2.0).abs() < 1e-9, "{}", r.push_n);
}

/// The paper's 2 deg test (about 0.5 N at the TCP) is fooled by the same plate: it starts
/// screwing on bare plate. This is why the default test is not the paper's.
#[test]
fn the_papers_hole_test_is_fooled_by_a_sticky_plate() {
    let mut c = sticky();
    c.mission.hole_test = HoleTestKind::Paper;
    let r = first_hole_test(c, 1, [0.05, 0.05], slide_then_hold);
    assert!(!r.in_hole_at_start);
    assert_eq!(
        r.end.as_ref().map(|e| e.0),
        Some(MissionState::Screwing),
        "{r:?}"
    );
}

/// The operator steers the true tip over the true hole at a steady 6 mm/s (slowing down near it
/// made the tip look blocked to the hole detector before it had dropped in), then stops once it
/// has dropped in; a second later it asks for the hole test.
fn steer_into_hole() -> impl Fn(f64, &Flight) -> Option<[f64; 2]> {
    let caught_at = std::cell::Cell::new(None::<f64>);
    move |t, f| {
        if in_hole(f) {
            let t0 = *caught_at.get().get_or_insert(t);
            caught_at.set(Some(t0));
            return (t - t0 < 1.0).then_some([0.0, 0.0]);
        }
        let (tip, hole) = tip_and_hole(f);
        let d = [hole[0] - tip[0], hole[1] - tip[1]];
        let n = d[0].hypot(d[1]).max(1e-9);
        let v = 0.006;
        Some([v * d[0] / n, v * d[1] / n])
    }
}

/// Seeds 1-3 at each clearance (not chosen); the hole 4 mm from the expected position.
#[test]
fn a_tip_in_the_hole_passes_the_hole_test_at_half_a_mm_and_at_one_and_a_half_mm_clearance() {
    for clearance in [0.0005, 0.0015] {
        for seed in 1..=3 {
            let mut c = SimConfig::default();
            c.wall.hole_clearance = clearance;
            // The hole detector off (its hold longer than any flight): the only hole test is the
            // one asked for once the tip is in. At 0.5 mm the steered tip can meet the rim before
            // it drops in, and the detector then starts a test on the plate (seed 3), which is
            // the detector's and the search's business, not the test's under test here.
            c.hole.hold_s = 1e3;
            let r = first_hole_test(c, seed, [0.004, 0.0], steer_into_hole());
            assert!(r.in_hole_at_start, "clearance {clearance}, seed {seed}");
            assert_eq!(
                r.end.as_ref().map(|e| (e.0, e.1.as_str())),
                Some((MissionState::Screwing, "hole_test_passed")),
                "clearance {clearance}, seed {seed}: {r:?}"
            );
        }
    }
}

/// Where the true tip was from the hole's axis when the screw started turning (m), and how the
/// mission ended, flown on from a hole test the operator asked for with the tip in the hole.
fn screw_in_after_the_hole_test(config: SimConfig, seed: u64) -> (Option<f64>, String, bool) {
    let mut f = Flight::new(&FlightSpec {
        config,
        seed,
        hole: Some([0.004, 0.0]),
        start: None,
        record: false,
    })
    .expect("a valid configuration");
    let steer = steer_into_hole();
    let mut t_search = None;
    let mut rho_at_start = None;
    let mut tested = false;
    while f.tick() {
        if !f.control_due() {
            continue;
        }
        tested |= f.state() == MissionState::HoleTest;
        match f.state() {
            MissionState::SearchPattern if rho_at_start.is_none() && !tested => {
                let t0 = *t_search.get_or_insert(f.t());
                match steer(f.t() - t0, &f) {
                    Some(v) => f.autopilot_mut().set_search_velocity(Some(v)),
                    None => f.autopilot_mut().request_hole_test(),
                }
            }
            MissionState::Screwing if rho_at_start.is_none() => {
                let (tip, hole) = tip_and_hole(&f);
                rho_at_start = Some((tip[0] - hole[0]).hypot(tip[1] - hole[1]));
            }
            _ => {}
        }
    }
    let r = f.result();
    (rho_at_start, r.reason.unwrap_or_default(), r.screwed_in)
}

/// A bore with more play (1.5 mm) than the M20 thread's engagement tolerance (1.35 mm): the
/// hole test leaves the tip against the bore's wall, where the screw cross-threads; the default
/// centring draws it to the centre the test's circle traced, and the screw goes in. Seeds 1-12,
/// not chosen; the clearance is a mission input (`capture_radius`). The centring stops as soon
/// as the estimated tip is within `centre_tolerance` (0.4 mm) of the centre, so where the tip
/// ends up carries the estimate's noise: over 30 seeds the median start was 0.35 mm from the
/// axis and the largest 1.23 mm, within the tolerance.
#[test]
fn a_tip_in_a_wide_bore_is_centred_before_the_screw_turns() {
    let tolerance = aeroscrew_sim::wall::ScrewParams::default().lateral_tolerance();
    let mut centred = Vec::new();
    for seed in 1..=12 {
        let mut c = SimConfig::default();
        c.wall.hole_clearance = 0.0015;
        c.search.coverage.capture_radius = 0.0015;
        c.hole.hold_s = 1e3;
        let (rho, why, screwed_in) = screw_in_after_the_hole_test(c.clone(), seed);
        let rho = rho.expect("the screw started");
        assert!(rho < tolerance, "seed {seed}: tip {rho} m from the axis");
        assert!(screwed_in, "seed {seed}: {why}");
        centred.push(rho);
        c.mission.hole_centring = false;
        let (rho, why, screwed_in) = screw_in_after_the_hole_test(c, seed);
        assert!(
            rho.is_some_and(|r| r > tolerance) && !screwed_in,
            "seed {seed}, without the centring: tip {rho:?} m from the axis, {why}"
        );
    }
    centred.sort_by(f64::total_cmp);
    let median = centred[centred.len() / 2];
    assert!(
        median < 0.5 * tolerance,
        "median start {median} m from the axis"
    );
}

/// A plate mounted 1.5 deg off the believed plane about both of its in-plane axes (2.1 deg in
/// all; the pose error's random part off, so the tilt is the only error): the plane fitted
/// through the sliding tip's depth measures the tilt, and the screw turned onto the measured
/// normal goes in; held level, against the hole's axis by 2.1 deg (beyond the socket's 0.7 deg of
/// play, within the thread's 3.6 deg), it stalls the servo. The hole 23 mm from the expected
/// position, so that the search has slid over more than the fit's 8 mm spread before it finds
/// it. Seeds 1-3 (not chosen): a flight whose search times out (seed 1 at this hole, with either
/// setting: the two fly the same search) says nothing about the alignment; the test needs two
/// that reached the screw.
#[test]
fn a_tilted_plate_is_measured_and_the_screw_is_turned_onto_its_normal() {
    let tilt = [1.5, -1.5];
    let fly = |align: bool, seed: u64| {
        let mut c = SimConfig::default();
        c.wall = c.wall.without_pose_error();
        c.wall.tilt_deg = tilt;
        c.mission.align_to_plate = align;
        aeroscrew_sim::fly(&FlightSpec {
            config: c,
            seed,
            hole: Some([0.02, -0.012]),
            start: None,
            record: false,
        })
    };
    let mut screwed = 0;
    for seed in 1..=3 {
        let (with, without) = (fly(true, seed), fly(false, seed));
        let reason = |r: &aeroscrew_sim::FlightResult| r.reason.clone().unwrap_or_default();
        if reason(&with) == "search_timeout" {
            assert_eq!(reason(&without), "search_timeout", "seed {seed}");
            continue;
        }
        // The fit reports (atan b, atan c) of x = a + b y + c z: the plate's yaw turns its
        // depth against y the other way.
        let fit = with.calibration.and_then(|c| c.plate_tilt_deg);
        let fit = fit.unwrap_or_else(|| panic!("seed {seed}: no tilt measured"));
        assert!(
            (fit[0] + tilt[0]).abs() < 0.2 && (fit[1] - tilt[1]).abs() < 0.2,
            "seed {seed}: measured {fit:?}, true yaw/pitch {tilt:?}"
        );
        assert!(with.screwed_in, "seed {seed}, aligned: {with:?}");
        assert!(
            !without.screwed_in && reason(&without) == "jammed",
            "seed {seed}, level: {without:?}"
        );
        screwed += 1;
    }
    assert!(screwed >= 2, "{screwed} of 3 flights reached the screw");
}
