//! End-to-end missions through the unchanged onboard software: approach, contact, search, hole
//! test, screwing, detaching, return home.

mod common;

use aeroscrew_onboard::MissionState;
use aeroscrew_sim::{FlightSpec, Outcome, SimConfig, fly};

fn state_of(name: &str) -> MissionState {
    *MissionState::ALL
        .iter()
        .find(|s| s.as_str() == name)
        .expect("known state")
}

/// Holes at different radii (0 to 2 cm) and directions around the expected position, on the
/// plate (not moved to where the vehicle truly puts its tip), with the default coverage search,
/// seed 1 (the first; not chosen). The search does not find every hole within its limit (91.8 %
/// of uniform holes in 1000 flights, README), so the test asks that every flight ends in a
/// success or a search timeout, never a crash or a screwing start outside the hole, that at
/// least half of the six are found, and that every found hole goes through the whole chain:
/// screwed in, tightened, detached, home.
#[test]
fn full_mission_succeeds_from_six_hole_offsets() {
    let mut found = 0;
    for hole in [
        [0.0, 0.0],
        [0.005, 0.005],
        [-0.003, 0.008],
        [0.0135, 0.0135],
        [0.02, 0.0],
        [-0.008, -0.004],
    ] {
        let r = fly(&FlightSpec {
            config: SimConfig::default(),
            seed: 1,
            hole: Some(hole),
            start: None,
            record: false,
        });
        assert_eq!(r.false_screwing_starts, 0, "hole {hole:?}");
        for w in r.transitions.windows(2) {
            assert_eq!(w[0].to, w[1].from);
        }
        for t in &r.transitions {
            assert!(
                MissionState::allowed(state_of(t.from), state_of(t.to)),
                "{} -> {}",
                t.from,
                t.to
            );
        }
        if r.outcome != Outcome::Success {
            assert_eq!(
                (r.outcome, r.reason.as_deref()),
                (Outcome::Aborted, Some("search_timeout")),
                "hole {hole:?}"
            );
            assert!(r.free_flight_at_end, "hole {hole:?}");
            continue;
        }
        found += 1;
        assert!(r.screwed_in && r.free_flight_at_end);
        // Tightened: at least the 0.5 N m of Sec. VI-A less the current reading's error, at most
        // the servo's stall torque (7.3 N m) and the shaft's inertia overshooting it. In the
        // default world (rotor vibration, the plate tilted against the belief) the screw binds
        // in its thread: median 1.08 N m, 99th percentile 5.9 N m over 918 successes of 1000.
        assert!(
            r.peak_screw_torque_nm > 0.45 && r.peak_screw_torque_nm < 8.0,
            "peak torque {}",
            r.peak_screw_torque_nm
        );
        let last: Vec<&str> = r.transitions.iter().rev().take(3).map(|t| t.to).collect();
        assert_eq!(
            last,
            ["trajectory_tracking", "detaching", "screwing"],
            "hole {hole:?}"
        );
    }
    assert!(found >= 3, "{found} of 6 holes found");
}

#[test]
fn same_seed_same_flight_bit_for_bit() {
    let spec = |seed| FlightSpec {
        config: SimConfig::default(),
        seed,
        hole: None,
        start: None,
        record: false,
    };
    let a = serde_json::to_string(&fly(&spec(42))).unwrap();
    let b = serde_json::to_string(&fly(&spec(42))).unwrap();
    assert_eq!(a, b);
    let c = serde_json::to_string(&fly(&spec(43))).unwrap();
    assert_ne!(a, c);
}

/// Fly the paper's star (Fig. 10's experiment) with the search centred in a corner of the plate
/// (0.085, 0.085) and the hole at the plate centre, out of the pattern's reach. (The coverage
/// search knows where the hard stops are and does not push into them.) The hole detector's depth
/// veto (`hole.min_depth`) is off, as the paper has it: with it the detector does not fire on a
/// tip held at the plate's surface by a hard stop at all (`the_depth_veto_keeps_hard_stops_from_
/// starting_hole_tests`), and these tests are of what the hole test does when it does.
fn fly_corner(config: SimConfig) -> aeroscrew_sim::FlightResult {
    let mut config = config;
    config.hole.min_depth = 0.0;
    fly_corner_as_is(config)
}

fn fly_corner_as_is(mut config: SimConfig) -> aeroscrew_sim::FlightResult {
    config.search.pattern = aeroscrew_onboard::mission::search::PatternKind::Star;
    config.mission.expected_hole = [0.085, 0.085];
    fly(&FlightSpec {
        config,
        seed: 1,
        hole: Some([0.0, 0.0]),
        start: None,
        record: false,
    })
}

/// Fig. 10: the search centred in a corner of the plate, against two raised borders, the hole
/// at the plate centre (out of reach of the pattern). The blocked tip looks like a tip in a hole
/// to the detector; the hole test's tilt moves it along the free directions and rejects it.
#[test]
fn corner_hard_stops_are_rejected_and_never_screwed() {
    let r = fly_corner(SimConfig::default());
    // The hole is out of reach: the only right end is to give up when the search time runs out.
    assert_eq!(
        (r.outcome, r.reason.as_deref()),
        (Outcome::Aborted, Some("search_timeout")),
        "{:?}",
        r.transitions
    );
    assert!(
        r.hole_tests >= 2,
        "the hard stops should fire the hole detector: {} tests",
        r.hole_tests
    );
    assert!(r.hard_stop_rejections >= 1 && r.hole_tests_failed >= 1);
    assert_eq!(r.false_screwing_starts, 0);
    assert!(
        r.transitions
            .iter()
            .any(|t| t.from == "hole_test" && t.to == "search_pattern"),
        "search must resume"
    );
    assert!(
        !r.transitions.iter().any(|t| t.to == "screwing"),
        "no screwing outside the hole"
    );
    assert!(r.free_flight_at_end);
}

/// The default depth veto: a tip pinned by two hard stops stays at the plate's surface, so the
/// hole detector never decides "in the hole" there and no hole test starts at a hard stop.
#[test]
fn the_depth_veto_keeps_hard_stops_from_starting_hole_tests() {
    let r = fly_corner_as_is(SimConfig::default());
    assert_eq!(
        (r.outcome, r.reason.as_deref()),
        (Outcome::Aborted, Some("search_timeout")),
        "{:?}",
        r.transitions
    );
    assert_eq!(r.hard_stop_rejections, 0, "{} hole tests", r.hole_tests);
    assert_eq!(r.false_screwing_starts, 0);
    assert!(r.free_flight_at_end);
}

/// Fig. 4's Screwing -> Search Pattern: a hole test made too lenient (50 mm tolerance) passes at a
/// hard stop, screwing starts outside the hole, the screw turns without advancing, and the mission
/// goes back to searching instead of tightening nothing.
#[test]
fn screw_that_does_not_advance_returns_to_the_search() {
    let mut config = SimConfig::default();
    // The paper's 2 deg test made lenient: the default test pushes a tip held at a hard stop
    // away from it past the stiction, further than any tolerance, and does not pass there.
    config.mission.hole_test = aeroscrew_onboard::mission::HoleTestKind::Paper;
    config.mission.hole_test_tolerance = 0.05;
    let r = fly_corner(config);
    assert!(
        r.false_screwing_starts >= 1,
        "the lenient test should pass at a hard stop"
    );
    assert!(
        r.transitions.iter().any(|t| t.from == "screwing"
            && t.to == "search_pattern"
            && t.reason == "screw_not_advancing"),
        "{:?}",
        r.transitions
    );
    assert!(!r.screwed_in);
    assert_eq!(r.outcome, Outcome::Aborted, "{:?}", r.reason);
    assert!(r.free_flight_at_end);
}

/// The mission through a slow loop: 16 ms from the IMU sample to the command on top of the control
/// period, at PX4 v1.17's 100 Hz DDS delivery (a 10 ms poll of `sensor_combined`) and at 250 Hz.
/// Through PX4 SITL the commands reach the mixer 4-24 ms after the sample; with the gains the
/// default world is tuned at, 12 ms of extra delay leaves the sliding attitude loop no phase
/// margin (`control::delay`) and the roll, then the pitch, loop oscillated with growing amplitude
/// in the search: before the gains were fitted to the delay, 2-4 % of 50 flights succeeded at 16
/// ms in either case (campaign seed 7000), and none of these eight at either rate (contact lost
/// again and again; at 250 Hz two struck the wall); with the fit six of eight at each rate. The
/// 100 Hz world integrates the IMU over the delivery interval (`imu.rate_hz = 100`, as PX4's
/// `IMU_INTEG_RATE 100` would), so that the rotor vibration is not aliased onto the slow delivery
/// (`docs/notebook/2026-12-22-loop-delay.md`). Seeds 1-8, the first eight, not chosen: the search
/// finds about 80 % of holes at this delay (50-flight campaigns), so at least four of eight must
/// succeed, every other flight end in a search timeout, none crash; the onboard software must have
/// measured the delay on arrival (the IMU samples' age) and slowed its sliding attitude loop for
/// it.
#[test]
fn the_mission_flies_with_16_ms_of_loop_delay_at_100_and_250_hz() {
    let mut px4_100 = SimConfig::default();
    px4_100.onboard.rate_hz.0 = 100.0;
    px4_100.imu.rate_hz = 100.0;
    px4_100.imu.poll_interval_s = 0.01;
    px4_100.imu.latency_s = 0.016;
    let mut at_250 = SimConfig::default();
    at_250.imu.latency_s = 0.016;
    for (name, config, half_period) in [("100 Hz", px4_100, 0.005), ("250 Hz", at_250, 0.002)] {
        let mut found = 0;
        for seed in 1..=8 {
            let spec = FlightSpec {
                config: config.clone(),
                seed,
                hole: None,
                start: None,
                record: false,
            };
            let r = fly(&spec);
            assert_ne!(
                r.outcome,
                Outcome::Crashed,
                "{name} seed {seed}: {:?}",
                r.reason
            );
            assert_eq!(r.false_screwing_starts, 0, "{name} seed {seed}");
            if r.outcome == Outcome::Success {
                found += 1;
            } else {
                assert_eq!(
                    r.reason.as_deref(),
                    Some("search_timeout"),
                    "{name} seed {seed}"
                );
            }
        }
        assert!(found >= 4, "{name}: {found} of 8 succeeded");
        // The delay the gains were fitted to: the samples' age plus the zero-order hold.
        let mut flight = aeroscrew_sim::flight::Flight::new(&FlightSpec {
            config: config.clone(),
            seed: 1,
            hole: None,
            start: None,
            record: false,
        })
        .expect("starts");
        while flight.t() < 3.0 && flight.tick() {}
        let d = flight.autopilot().loop_delay();
        assert!((d - (0.016 + half_period)).abs() < 1.5e-3, "{name}: {d}");
        let sliding = flight.autopilot().pose_controller().delay_scales()[2];
        assert!(sliding[1] < 0.8 && sliding[1] > 0.1, "{name}: {sliding:?}");
    }
}
