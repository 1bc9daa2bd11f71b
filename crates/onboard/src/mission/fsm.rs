//! The aerial screwing state machine of Sec. IV-D (Fig. 4): its states, its transitions, and
//! the mission parameters that drive it. The logic that evaluates the guards runs in
//! [`crate::autopilot`], which owns the estimates and detectors the guards read.

use serde::{Deserialize, Serialize};

/// States of Fig. 4.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum MissionState {
    /// Free flight along the reference trajectory (approach, or return home).
    #[default]
    TrajectoryTracking,
    /// Contact detected; force control on.
    Contact,
    /// Sliding the tip along the search pattern.
    SearchPattern,
    /// Verifying the tip is in the hole with a 2 deg attitude displacement.
    HoleTest,
    /// Turning the screw with wrench coupling on.
    Screwing,
    /// Pulling off the screw head.
    Detaching,
}

impl MissionState {
    /// Name used in logs and JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::TrajectoryTracking => "trajectory_tracking",
            Self::Contact => "contact",
            Self::SearchPattern => "search_pattern",
            Self::HoleTest => "hole_test",
            Self::Screwing => "screwing",
            Self::Detaching => "detaching",
        }
    }

    /// All states.
    pub const ALL: [MissionState; 6] = [
        Self::TrajectoryTracking,
        Self::Contact,
        Self::SearchPattern,
        Self::HoleTest,
        Self::Screwing,
        Self::Detaching,
    ];

    /// The transitions of Fig. 4, plus the recovery and abort transitions added here:
    /// contact lost in Contact or Search Pattern -> Trajectory Tracking (re-approach), and
    /// Contact/Search Pattern/Hole Test/Screwing -> Detaching on an abort.
    pub fn allowed(from: MissionState, to: MissionState) -> bool {
        use MissionState::*;
        matches!(
            (from, to),
            (TrajectoryTracking, Contact)
                | (Contact, SearchPattern)
                | (Contact, HoleTest)
                | (Contact, TrajectoryTracking)
                | (Contact, Detaching)
                | (SearchPattern, HoleTest)
                | (SearchPattern, TrajectoryTracking)
                | (SearchPattern, Detaching)
                | (HoleTest, Screwing)
                | (HoleTest, SearchPattern)
                | (HoleTest, Detaching)
                | (Screwing, Detaching)
                | (Screwing, SearchPattern)
                | (Detaching, TrajectoryTracking)
        )
    }
}

/// Why a transition was taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reason {
    /// Contact confidence above its threshold.
    ContactDetected,
    /// Contact force settled; start searching.
    ContactSettled,
    /// In-hole confidence above threshold for 1 s with contact for 1 s.
    HoleDetected,
    /// A set-down after a near miss sank into the bore (`mission::setdown`).
    SetDownSank,
    /// A hole test was asked for from outside ([`crate::Autopilot::request_hole_test`]).
    HoleTestRequested,
    /// The tip held its position through the test.
    HoleTestPassed,
    /// The tip moved during the test.
    HoleTestFailed,
    /// The hole test ran into its time limit.
    HoleTestTimeout,
    /// The screw turned but did not advance.
    ScrewNotAdvancing,
    /// The manipulator reported Tightened after the full thread length.
    Tightened,
    /// Contact lost.
    ContactLost,
    /// The TCP is free of the wall again.
    Detached,
    /// Hole not found within the search time limit.
    SearchTimeout,
    /// Tightened before the screw could have reached its head (cross-threaded or jammed).
    Jammed,
    /// The screw did not tighten within the screwing time limit.
    ScrewingTimeout,
    /// The estimator has no valid pose (motion capture lost too long).
    EstimatorLost,
    /// Contact was lost too often.
    ContactLostRepeatedly,
}

impl Reason {
    /// Name used in logs and JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::ContactDetected => "contact_detected",
            Self::ContactSettled => "contact_settled",
            Self::HoleDetected => "hole_detected",
            Self::SetDownSank => "set_down_sank",
            Self::HoleTestRequested => "hole_test_requested",
            Self::HoleTestPassed => "hole_test_passed",
            Self::HoleTestFailed => "hole_test_failed",
            Self::HoleTestTimeout => "hole_test_timeout",
            Self::ScrewNotAdvancing => "screw_not_advancing",
            Self::Tightened => "tightened",
            Self::ContactLost => "contact_lost",
            Self::Detached => "detached",
            Self::SearchTimeout => "search_timeout",
            Self::Jammed => "jammed",
            Self::ScrewingTimeout => "screwing_timeout",
            Self::EstimatorLost => "estimator_lost",
            Self::ContactLostRepeatedly => "contact_lost_repeatedly",
        }
    }

    /// Whether this reason aborts the mission.
    pub fn is_abort(self) -> bool {
        matches!(
            self,
            Self::SearchTimeout
                | Self::Jammed
                | Self::ScrewingTimeout
                | Self::EstimatorLost
                | Self::ContactLostRepeatedly
        )
    }
}

/// One transition.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// Onboard time, s.
    pub t: f64,
    /// Left state.
    pub from: MissionState,
    /// Entered state.
    pub to: MissionState,
    /// Why.
    pub reason: Reason,
}

/// How the mission ended (onboard view).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MissionEnd {
    /// Screw tightened, back home.
    Completed,
    /// Gave up and came home.
    Aborted(Reason),
}

/// The hole test (Sec. IV-D): the tip is pushed laterally by tilting the vehicle with its body
/// held, round a full circle of directions; it passes if the tip holds its position.
///
/// A tip held on bare plate by friction holds too, as long as the push stays below the
/// stiction `mu_s N`: the paper's 2 deg tilt pushes with about 0.5 N at the TCP, which a plate
/// of mu_s 0.25 holds at the paper's 2 N (measured: with mu_k 0.25 / mu_s 0.30 the paper's test
/// passed on bare plate in 151 of 200 flights, 844 screwing starts outside the hole).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HoleTestKind {
    /// The paper's: a fixed tilt of `hole_test_deg` after a `hole_test_ramp_s` ramp, one circle
    /// in `hole_test_circle_s`; passes when the circle ends with the tip within
    /// `hole_test_tolerance` of where it started.
    Paper,
    /// Friction-proof (default): the test may pass only once it has pushed the tip in every
    /// direction with at least the calibration's hole-test push (`stiction_margin` times the
    /// stiction measured in flight, `crate::calibration`). It starts as the paper's; while the
    /// estimated lateral contact force along the push direction is short of that push, the tilt
    /// grows at `hole_test_rate_deg_s` (up to `hole_test_max_deg`) and the circle waits; the circle
    /// advances only while the push is reached. The physics: on bare plate a tip cannot hold
    /// against a lateral force above `mu_s N`, so it slides and moves beyond
    /// `hole_test_tolerance` (a hard stop holds it in the directions into the stop only, and the
    /// circle pushes it away from the stop too); in the hole the bore wall holds it against any
    /// push in every direction, within the clearance. The estimated force lags the true one
    /// through the wrench estimator's filter while the tilt grows, so the true push is at least
    /// the estimated one there; the margin covers the estimate's error.
    Friction,
}

/// Mission definition and the timing rules of the state machine. Positions in W.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MissionParams {
    /// Believed x of the wall surface in W, m (the wall is a vertical plane facing +x). Default 0.
    pub wall_x: f64,
    /// Believed centre of the plate on the wall, (y, z) in W, m. Default (0, 1.5).
    pub plate_center: [f64; 2],
    /// Believed half width of the square plate, m. Sec. VI-A: 20 cm square, so 0.1.
    pub plate_half_size: f64,
    /// Expected hole position (the search-pattern centre, origin of H), (y, z) from the plate
    /// centre, m. Default (0, 0).
    pub expected_hole: [f64; 2],
    /// Distance of the TCP from the wall at home (take-off and return), m. Default 0.5.
    pub home_distance: f64,
    /// Free-flight reference speed, m/s. Default 0.15.
    pub cruise_speed: f64,
    /// Reference speed in the last `creep_distance` before the wall, m/s. Default 0.03.
    pub creep_speed: f64,
    /// Distance from the believed wall below which the approach creeps, m. Default 0.05.
    pub creep_distance: f64,
    /// Reference speed in the last `touch_distance` before the believed wall, m/s: the speed of
    /// the first touch. Not in the paper; default 0.01: the stiff plate (5e4 N/m) on the 5.25 kg
    /// vehicle answers an impact at v with about v sqrt(k m) + c v = 6.6 N per 0.01 m/s, and the
    /// plastic tip and the plate's force sensor want under 10 N.
    pub touch_speed: f64,
    /// Distance from the believed wall below which the approach touches at `touch_speed`, m.
    /// Default 0.015: the wall's position is known to about +-1 cm, plus the vehicle's lag.
    pub touch_distance: f64,
    /// How far behind the believed surface the approach reference ends, m. Default 0.03.
    pub approach_overshoot: f64,
    /// Time in Contact before the search starts, s. Default 1.
    pub contact_settle_s: f64,
    /// Desired contact force, N. Table I: 2 N.
    pub contact_force: f64,
    /// Desired contact force while the tip slides in Search Pattern, N. Not in the paper, which
    /// pushes with its 2 N throughout. Over the bore the tip must sink the wall's catch depth
    /// before it reaches the far rim; the push sets how fast (`sqrt(2 h m / F)`), while the
    /// friction it drops as the tip leaves the surface (`mu F`, held by the body at the end of the
    /// 0.65 m shaft) flings the tip across the bore by a distance that does not depend on `F`. A
    /// firmer push therefore widens the swath the tip catches the hole in; it also raises
    /// stiction, and a tip held by it looks like a tip in the hole to the detector. The Hole
    /// Test, the screwing and every other contact state keep `contact_force`, and so does the
    /// search until the hole detector's depth veto is armed (`hole.min_depth`, once the wall is
    /// learnt over `hole.wall_min_travel` of sliding): a tip held by stiction at the start of the
    /// search, before the wall is known, is one the veto cannot yet tell from a tip in the hole.
    /// A firmer push also deepens the near-miss dip (the support lost over the bore is the push)
    /// against the sensor noise, which does not grow with it. Default 4.5 N, measured in the
    /// randomized worlds (`configs/randomize.toml`, 400 flights, seed 2001; success and rejected
    /// hole tests per flight): with the veto-armed rule 63.7 % (0.03) at 2.5 N, 69.2 % (0.04) at
    /// 3.5 N, 73.8 % (0.07) at 4.5 N, 73.2 % (0.15) at 5.5 N, 69.2 % (0.20) at 7 N; without it,
    /// pushing `search_contact_force` from the first period of the search, 66.5 % (0.09) at 2.5
    /// N, 68.8 % (0.13) at 3 N, 70.5 % (0.26) at 3.5 N, 72.2 % (0.42) at 4.5 N, every rejected
    /// test of those at 3.5 N started 1.5 s into the search (the detector's window and hold).
    /// On seed 2002, not looked at while choosing: 72.2 % (0.06) at 4.5 N against 65.5 % (0.07)
    /// at 2.5 N without the rule. The default world (1000 flights, seeds 1 and 5): 97.9 and
    /// 97.7 % at 4.5 N against 98.3 and 98.3 % at 2.5 N. At 5.25 kg the 4.5 N is 9 % of the
    /// weight. Measured before the set-downs and the depth veto (1000 flights, seed 1, uniform
    /// prior; closed-loop capture, `cargo run --release -p aeroscrew-sim --example capture`: at a
    /// 2.5 cm/s reference the half-width caught in at least half the passes is 0.7 mm at 2 N and
    /// 2.5 N, 0.8 mm at 4 N): 87.0 % success at 2 N, 90.2 % at 2.5 N (0.036 rejected hole tests
    /// per flight), 90.9 % at 3 N (0.45), 90.4 % at 3.5 N (1.6): then the stuck tip cost more in
    /// rejected tests than the firmer push gained.
    pub search_contact_force: f64,
    /// Contact force demanded while detaching (negative: pulling), N. Default -1.
    pub detach_force: f64,
    /// Total search time (Search Pattern and Hole Test) before the mission aborts, s. Default 120.
    pub search_time_limit_s: f64,
    /// Which hole test: `friction` (default) or `paper` (`configs/paper.toml`); see
    /// [`HoleTestKind`].
    pub hole_test: HoleTestKind,
    /// Hole-test attitude displacement, degrees. Sec. VI-A: 2 deg. The paper's test tilts by
    /// this throughout; the friction-proof test starts at it and tilts further until it pushes
    /// as hard as the calibration asks.
    pub hole_test_deg: f64,
    /// Largest tilt of the friction-proof hole test, degrees. Default 12: the pinned tip's
    /// lateral stiffness through the soft attitude loop is about 11 N/rad in yaw and 15 N/rad in
    /// pitch (`K_Pq K_Pt L / (K_Pq + K_Pt L^2)`), so 12 deg reaches 2.3 N, above 1.5 x the
    /// stiction of mu_s 0.6 at 2 N; the body itself turns only about an eighth of it while the
    /// tip is held.
    pub hole_test_max_deg: f64,
    /// Rate at which the friction-proof test raises its tilt while the push is short of the
    /// calibration's, degrees per second. Default 4 (the paper's 2 deg in its 0.5 s ramp).
    pub hole_test_rate_deg_s: f64,
    /// Ramp of the hole-test tilt, s. Default 0.5.
    pub hole_test_ramp_s: f64,
    /// Duration of one circle of the tilt direction, s. Default 4.
    pub hole_test_circle_s: f64,
    /// Hole-test time limit, s. Sec. VI-C: 5.5 s for the paper's 2 deg test (its 0.5 s ramp and
    /// 4 s circle pass in 4.5 s; `configs/paper.toml`). Default 9 s: the friction-proof test
    /// may first raise its tilt for up to 2.5 s (2 to 12 deg at 4 deg/s) before its circle.
    pub hole_test_limit_s: f64,
    /// Lateral TCP motion that fails the test, m. Default 5 mm: the tilt would move a free tip
    /// 23 mm; in the hole it can cross the bore's 2 mm play, plus ~1 mm of estimate error from
    /// the attitude on the 0.65 m shaft (a 3 mm tolerance failed tests with the tip in the hole).
    pub hole_test_tolerance: f64,
    /// Turn the screw's axis onto the plate's normal measured in flight (the plane fitted
    /// through the sliding tip's estimated depth, `Calibration::plate_tilt_deg`) from the hole
    /// test on, instead of holding the vehicle level. Not in the paper; default true. The
    /// thread engages only within `atan(P / 2d)` = 3.6 deg (M20 x 2.5) of the hole's axis, and
    /// a screw held tilted against it beyond the socket's tilt play (0.7 deg) bends the tool and
    /// loads the thread's flanks, which can stall the servo: a plate mounted 1 deg off the
    /// believed plane, which motion-capture markers or a tape measure easily leave, jams it.
    pub align_to_plate: bool,
    /// Centre the tip in the bore before the screw turns (the friction-proof hole test only).
    /// Not in the paper; default true. Pushed round the bore, the held tip traces the bore's
    /// wall, so the mean of the estimated tip over the test's circle is the bore's centre; once
    /// round, the lateral reference goes there. The thread engages only within its flank depth
    /// of the axis (0.54 P: 1.35 mm for M20 x 2.5); a tip left against the wall of a bore with
    /// more play than that cross-threads and jams (1.45 mm of clearance, 100 flights: 96 jammed
    /// without the centring).
    pub hole_centring: bool,
    /// Distance from the found centre within which the screw may start, m. Default 0.4 mm: a
    /// third of the M20 thread's 1.35 mm engagement tolerance, leaving the rest to the tip's
    /// estimate error over the seconds of the test (0.1-0.3 mm) and the tool's bending.
    pub centre_tolerance: f64,
    /// Speed of the reference drawing the tip to the centre, m/s. Default 0.005: slid that
    /// slowly, the tip stops on the floor's friction (mu 0.15 under 2 N on the 5.25 kg
    /// vehicle: 0.06 m/s^2) within 0.2 mm.
    pub centre_speed: f64,
    /// Longest wait for the tip to reach the centre, s; then the screw starts where the tip is
    /// (a jam is then detected while screwing). Default 2.
    pub centre_limit_s: f64,
    /// Screw thread pitch, m. M20 coarse: 2.5 mm.
    pub screw_pitch: f64,
    /// Thread length the screw must advance before its head seats, m. Default 12 mm.
    pub screw_thread_length: f64,
    /// Turns after which an unmoved screw counts as not advancing. Default 1.5.
    pub no_advance_turns: f64,
    /// Fraction of the pitch-times-turns advance below which the screw is not advancing. Default 0.4.
    pub min_advance_ratio: f64,
    /// Fraction of the thread length that must have been turned for a Tightened report to count
    /// as a seated screw (else: jammed). Default 0.8.
    pub min_thread_fraction: f64,
    /// Screwing time limit, s. Default 60.
    pub screwing_limit_s: f64,
    /// TCP distance out from the wall estimate that counts as detached, m. Default 0.02.
    pub detach_distance: f64,
    /// Detaching time limit (then free flight is resumed anyway), s. Default 10.
    pub detach_limit_s: f64,
    /// Distance from home that counts as arrived, m. Default 0.05.
    pub home_tolerance: f64,
    /// Time at home before the mission ends, s. Default 1.
    pub home_hold_s: f64,
    /// Motion capture silent this long: estimator lost, abort, s. Default 1.
    pub mocap_timeout_s: f64,
    /// Contact losses during one mission before it aborts. Default 5.
    pub max_contact_losses: u32,
}

impl Default for MissionParams {
    fn default() -> Self {
        Self {
            wall_x: 0.0,
            plate_center: [0.0, 1.5],
            plate_half_size: 0.1,
            expected_hole: [0.0, 0.0],
            home_distance: 0.5,
            cruise_speed: 0.15,
            creep_speed: 0.03,
            creep_distance: 0.05,
            touch_speed: 0.01,
            touch_distance: 0.015,
            approach_overshoot: 0.03,
            contact_settle_s: 1.0,
            contact_force: 2.0,
            search_contact_force: 4.5,
            detach_force: -1.0,
            search_time_limit_s: 120.0,
            hole_test: HoleTestKind::Friction,
            hole_test_deg: 2.0,
            hole_test_max_deg: 12.0,
            hole_test_rate_deg_s: 4.0,
            hole_test_ramp_s: 0.5,
            hole_test_circle_s: 4.0,
            hole_test_limit_s: 9.0,
            hole_test_tolerance: 0.005,
            align_to_plate: true,
            hole_centring: true,
            centre_tolerance: 0.0004,
            centre_speed: 0.005,
            centre_limit_s: 2.0,
            screw_pitch: 0.0025,
            screw_thread_length: 0.012,
            no_advance_turns: 1.5,
            min_advance_ratio: 0.4,
            min_thread_fraction: 0.8,
            screwing_limit_s: 60.0,
            detach_distance: 0.02,
            detach_limit_s: 10.0,
            home_tolerance: 0.05,
            home_hold_s: 1.0,
            mocap_timeout_s: 1.0,
            max_contact_losses: 5,
        }
    }
}

impl MissionParams {
    /// The contact force the admittance filter's force controller tracks in `state`, N
    /// (positive: the wall pushes the vehicle out); `None` in free flight, where it is off:
    /// `detach_force` while detaching, `search_contact_force` while the tip slides in Search
    /// Pattern once `wall_learnt` (the hole detector's depth veto is armed,
    /// `HoleDetector::wall_travelled`) and `contact_force` before, `contact_force` in every
    /// other contact state (`search_contact_force`'s doc comment says why).
    pub fn desired_contact_force(&self, state: MissionState, wall_learnt: bool) -> Option<f64> {
        match state {
            MissionState::TrajectoryTracking => None,
            MissionState::Detaching => Some(self.detach_force),
            MissionState::SearchPattern if wall_learnt => Some(self.search_contact_force),
            _ => Some(self.contact_force),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_search_pushes_with_its_own_force_and_every_other_contact_state_with_the_papers() {
        let m = MissionParams {
            search_contact_force: 3.0,
            ..MissionParams::default()
        };
        assert_eq!(
            m.desired_contact_force(MissionState::TrajectoryTracking, true),
            None
        );
        assert_eq!(
            m.desired_contact_force(MissionState::SearchPattern, true),
            Some(3.0)
        );
        // Before the wall is learnt the search pushes with the paper's force.
        assert_eq!(
            m.desired_contact_force(MissionState::SearchPattern, false),
            Some(2.0)
        );
        assert_eq!(
            m.desired_contact_force(MissionState::Detaching, true),
            Some(-1.0)
        );
        for s in [
            MissionState::Contact,
            MissionState::HoleTest,
            MissionState::Screwing,
        ] {
            assert_eq!(m.desired_contact_force(s, true), Some(2.0));
        }
    }

    #[test]
    fn no_state_transitions_to_itself_and_every_state_is_reachable() {
        for s in MissionState::ALL {
            assert!(!MissionState::allowed(s, s));
            assert!(
                MissionState::ALL
                    .iter()
                    .any(|&f| MissionState::allowed(f, s)),
                "{s:?} unreachable"
            );
        }
        assert!(!MissionState::allowed(
            MissionState::SearchPattern,
            MissionState::Screwing
        ));
    }
}
