//! The coverage search (`configs/coverage.toml`) in whole missions: the tip finds the hole from
//! several offsets around the expected position, and next to a hard stop, where the map is cut
//! by the plate's raised border (the search must neither push into the border nor count the
//! plate beyond it).

use aeroscrew_onboard::mission::HolePrior;
use aeroscrew_onboard::mission::search::PatternKind;
use aeroscrew_sim::{FlightSpec, Outcome, SimConfig, fly};

fn fly_with(
    expected: [f64; 2],
    hole: [f64; 2],
    prior: HolePrior,
    plate_error: bool,
) -> aeroscrew_sim::FlightResult {
    let mut config = SimConfig::default();
    if !plate_error {
        config.wall = config.wall.without_pose_error();
    }
    config.search.pattern = PatternKind::Coverage;
    config.mission.expected_hole = expected;
    config.search.prior = prior;
    fly(&FlightSpec {
        config,
        seed: 2,
        hole: Some(hole),
        start: None,
        record: false,
    })
}

#[test]
fn coverage_search_finds_the_hole_from_several_offsets_and_beside_a_hard_stop() {
    let uniform = HolePrior::default();
    for (expected, hole, prior, plate_error) in [
        // On the world with model error (seed 2's true vehicle). Holes within about 1 cm of the
        // expected position are often not found within the search limit: the spiral starts at
        // 3 mm and leaves the disc inside it to the gap filling (README, issue 10).
        ([0.0, 0.0], [-0.004, 0.021], uniform, true),
        ([0.0, 0.0], [0.015, 0.010], uniform, true),
        (
            [0.0, 0.0],
            [-0.006, -0.009],
            HolePrior::gaussian(0.01),
            true,
        ),
        // Expected 1.5 cm from the right border: the tip's centre stops at 0.0915 m, so the
        // map ends 6.5 mm right of the expected position; the hole is 0.5 mm inside the stop.
        // On a plate where the mission believes it: the map ends at the believed stop, and a
        // plate shifted by its pose error (up to 3 mm in the default world) can carry a hole
        // this close to its border beyond the believed stop, where the search never looks (on
        // seed 2 it does: search_timeout). What this case tests is the search beside the stop.
        ([0.085, 0.0], [0.091, -0.005], uniform, false),
    ] {
        let r = fly_with(expected, hole, prior, plate_error);
        assert_eq!(
            r.outcome,
            Outcome::Success,
            "expected {expected:?}, hole {hole:?}: {:?} {:?}",
            r.outcome,
            r.reason
        );
        assert_eq!(r.false_screwing_starts, 0);
        assert!(r.search_time_s.is_some_and(|t| t < 120.0));
    }
}
