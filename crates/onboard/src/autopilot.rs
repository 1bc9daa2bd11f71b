//! The whole onboard stack in one step: estimation, detection, the aerial screwing state machine,
//! admittance, pose control and allocation. It is fed only what the real vehicle has (IMU, motion
//! capture, servo feedback) and returns rotor-speed and servo commands.
//!
//! External-force feed-forward (Eqs. 6-7) by state, a departure from the paper's "all axes":
//! - free flight: on all axes, as printed, except on the normal while creeping up to the wall
//!   (the first touch comes before contact is detected, and would be fed forward); there the
//!   free-flight part is fed forward instead;
//! - every contact state: only the free-flight external force (wind, a weak rotor) learnt before
//!   the wall was near, not the contact. On the normal the feed-forward cancels the wall's reaction, which
//!   comes back late through the estimator lag (1/K_f = 0.1 s) and the rotor lag: the vehicle
//!   bounces off the wall (`shared/notes/contact-loop.md`); the admittance filter already uses the
//!   estimate there. Laterally the estimate is a reaction too (stiction, the bore, the hard
//!   stops): feeding it forward integrates the push while the tip is stuck, and the tip breaks
//!   away in a burst too fast to drop into a hole it crosses. Measured over a 200-flight
//!   campaign: success 46 % with lateral feed-forward in the search, 52 % without.
//!
//! External-torque feed-forward, an addition to Eq. (7) (which feeds forward no torque): in
//! Contact and Search Pattern the estimated pitch and yaw torques are subtracted too. Friction at
//! the TCP acts on a 0.65 m lever; with attitude gains soft enough for the paper's 0.5 N hole test
//! (K_Pq ~ 8-12 N m/rad), the 0.3 N of sliding friction would yaw the vehicle by about 1.4 deg and
//! leave the tip 1.5-2 cm behind the pattern, stuck at every ray end long enough to fake a hole.
//! The torque is a reaction bounded by mu N times the lever, so feeding it forward cannot run away.
//! It is off in the Hole Test (it would cancel the very reaction the test looks for) and after.
//!
//! The position integral is frozen on the contact normal in contact: the force controller's
//! integral owns that steady state, and two integrators fighting over it wind up.

use crate::calibration::{Calibration, CalibrationInput, Calibrator, Configured};
use crate::control::admittance::AdmittanceMode;
use crate::control::pose::{PoseEstimate, PoseOutput, PoseSetpoint};
use crate::control::{Admittance, Allocator, PoseController};
use crate::detection::contact::{ContactInput, ContactOutput};
use crate::detection::hole::{HoleInput, HoleOutput};
use crate::detection::{ContactDetector, HoleDetector};
use crate::estimation::wrench::WrenchInput;
use crate::estimation::{Ekf, WrenchEstimator};
use crate::math::{ExpMemo, Mat3, Quat, Vec3, all_finite, attitude_error, diag3, v3};
use crate::mission::fsm::{HoleTestKind, MissionEnd, Reason};
use crate::mission::search::{PatternKind, PlateBounds};
use crate::mission::setdown::{SetDownInput, SetDownOutput};
use crate::mission::{
    CoverageSearch, ManipulatorFsm, MissionState, SearchPattern, SetDown, SetDownPhase, Transition,
};
use crate::params::{GRAVITY, OnboardParams, ParamError};
use nalgebra::Vector6;

pub use crate::mission::manipulator::{ServoCommand, ServoFeedback};

/// Time over which the TCP lever of the search is blended in when the tip is drawn to the
/// bore's centre, s.
const CENTRING_BLEND_S: f64 = 0.5;
/// One IMU sample.
#[derive(Clone, Copy, Debug)]
pub struct ImuSample {
    /// Sample time, s.
    pub t: f64,
    /// Specific force in B, m/s^2.
    pub accel_b: Vec3,
    /// Angular rate in B, rad/s.
    pub gyro_b: Vec3,
}

/// One motion-capture pose, delivered after its latency.
#[derive(Clone, Copy, Debug)]
pub struct MocapSample {
    /// Capture time stamp, s.
    pub t_capture: f64,
    /// Measured p_WB, m.
    pub p_wb: Vec3,
    /// Measured q_WB.
    pub q_wb: Quat,
}

/// Everything the onboard software receives in one control period.
#[derive(Clone, Copy, Debug)]
pub struct Inputs {
    /// Onboard clock, s.
    pub t: f64,
    /// The newest IMU sample, if one arrived.
    pub imu: Option<ImuSample>,
    /// The newest motion-capture pose, if one arrived.
    pub mocap: Option<MocapSample>,
    /// Servo readings.
    pub servo: ServoFeedback,
}

/// Commands of one control period.
#[derive(Clone, Copy, Debug)]
pub struct Outputs {
    /// Rotor speed commands, rad/s, within the rotor limits.
    pub rotor_speeds: [f64; 6],
    /// Screwdriver servo command.
    pub servo: ServoCommand,
    /// Mission state after this step.
    pub state: MissionState,
    /// Transition taken in this step, if any.
    pub transition: Option<Transition>,
    /// Set once the mission has ended (back home).
    pub end: Option<MissionEnd>,
}

/// Signals for logs and figures (all onboard estimates or references, never truth).
#[derive(Clone, Copy, Debug, Default)]
pub struct Telemetry {
    /// Onboard time, s.
    pub t: f64,
    /// Estimated TCP in H, m.
    pub p_ht: Vec3,
    /// Desired TCP in H (after the admittance filter), m.
    pub p_ht_des: Vec3,
    /// Reference TCP in H (before the admittance filter), m.
    pub p_ht_ref: Vec3,
    /// Estimated p_WB, m.
    pub p_wb: Vec3,
    /// Estimated q_WB as (w, x, y, z).
    pub q_wb: [f64; 4],
    /// Estimated external force in W, N.
    pub f_ext_w: Vec3,
    /// Estimated external torque in B, N m.
    pub tau_ext_b: Vec3,
    /// Estimated contact force in W: the external force less the free-flight part learnt before
    /// the wall was near, N.
    pub f_contact_w: Vec3,
    /// Commanded torque in B, N m.
    pub tau_cmd_b: Vec3,
    /// Commanded force in W, N.
    pub f_cmd_w: Vec3,
    /// Attitude error (Eq. 5) in B, rad; z is the yaw error.
    pub attitude_error: Vec3,
    /// Contact detector.
    pub contact: ContactOutput,
    /// Hole detector.
    pub hole: HoleOutput,
    /// Coupling force f_coup, N.
    pub f_coup: Vec3,
    /// Search pattern pass.
    pub search_pass: u32,
    /// Rotor speed commands, rad/s.
    pub rotor_speeds: [f64; 6],
    /// What the calibration stage has measured and the thresholds it chose.
    pub calibration: Calibration,
    /// The hole test's tilt amplitude, rad (0 outside the Hole Test).
    pub hole_test_tilt: f64,
    /// The hole test's lateral push along its direction, from the contact-force estimate, N
    /// (0 outside the Hole Test).
    pub hole_test_push: f64,
    /// The bore's centre the hole test's circle traced, H (y, z), m, while the tip is drawn to
    /// it (`mission.hole_centring`); `None` otherwise.
    pub hole_centre: Option<[f64; 2]>,
    /// Estimated speed of the TCP across the wall, m/s.
    pub tcp_lateral_speed: f64,
    /// Phase of the set-downs after a near miss (`mission::setdown`).
    pub set_down: SetDownPhase,
    /// The contact force the admittance filter's force controller tracks in the state after
    /// this step, N; `None` in free flight (`MissionParams::desired_contact_force`: the search
    /// holds `contact_force` until the hole detector's depth veto is armed, then
    /// `search_contact_force`).
    pub f_des: Option<f64>,
}

/// Acceleration of the free-flight reference, m/s^2.
const REF_ACCEL: f64 = 0.25;

/// Time constant of the free-flight external wrench learnt before contact, s.
const FREE_WRENCH_FILTER_S: f64 = 1.0;

/// Longest control period taken from the clock, in nominal periods: a gap beyond it (samples
/// lost on the wire) integrates as this many periods. Four covers two lost samples of PX4's
/// 100 Hz DDS stream (up to 36 ms).
pub const MAX_PERIODS: f64 = 4.0;
/// Distance from the believed hard stops within which a push on the tip is not taken for
/// friction by the calibration, m (the plate's true place is known to a few mm).
const NEAR_STOP: f64 = 0.005;

/// Time constant of the filter on the IMU samples' age, s: the loop delay the gains are fitted to
/// follows a link's latency over a second, not one late sample.
const IMU_AGE_FILTER_S: f64 = 1.0;

/// The largest IMU-sample age the delay measurement takes, s (a sample older than this is taken
/// as this old): the gains' fit does not go below [`crate::control::delay::MIN_SCALE`] anyway.
const MAX_IMU_AGE_S: f64 = 0.1;

/// The loop delay's change that refits the gains, s.
pub const DELAY_REFIT_S: f64 = 0.25e-3;

/// A computed [`Autopilot::r_plate`] (see its field `plate_memo`).
#[derive(Clone, Copy, Debug)]
struct PlateMemo {
    tilt_bits: [u64; 2],
    s_bits: u64,
    psi: f64,
    theta: f64,
    r: Mat3,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Goal {
    Approach,
    Home,
}

/// Stage 1's result: the EKF's estimate of this period, with the TCP in H.
#[derive(Clone, Copy, Debug)]
struct Estimate {
    /// p_WB, m.
    p_wb: Vec3,
    /// Body velocity in W, m/s.
    v_wb: Vec3,
    /// R_WB.
    r_wb: Mat3,
    /// Angular rate in B, rad/s.
    omega_b: Vec3,
    /// TCP in H, m.
    p_ht: Vec3,
    /// Speed of the TCP across the wall (H y, z), m/s.
    tcp_lateral_speed: f64,
    /// Velocity of the TCP across the wall (H y, z), m/s.
    v_ht_lateral: [f64; 2],
}

/// Stage 2's result: the estimated external wrench and the contact part of it.
#[derive(Clone, Copy, Debug)]
struct WrenchEstimate {
    /// Estimated external force in W, N (Eq. 9).
    f_ext: Vec3,
    /// Estimated external torque in B, N m (Eq. 10).
    tau_ext: Vec3,
    /// `f_ext` less the free-flight force learnt before contact, N.
    f_contact: Vec3,
    /// `tau_ext` less the free-flight torque learnt before contact, N m.
    tau_contact: Vec3,
    /// Creeping up to the wall: the free-flight wrench is not learnt, nor the normal fed forward.
    near_wall: bool,
}

/// Stage 3's result.
#[derive(Clone, Copy, Debug)]
struct Detections {
    contact: ContactOutput,
    hole: HoleOutput,
}

/// The onboard software.
#[derive(Clone, Debug)]
pub struct Autopilot {
    params: OnboardParams,
    /// This control period's length, s (see [`Autopilot::period_of`]).
    dt: f64,
    /// The nominal period, `1 / onboard.rate_hz`, s.
    nominal_dt: f64,
    /// Onboard clock of the last step, s.
    last_step_t: Option<f64>,
    allocator: Allocator,
    inertia: Mat3,
    p_bt: Vec3,
    p_wh: Vec3,
    ekf: Ekf,
    wrench: WrenchEstimator,
    pose: PoseController,
    admittance: Admittance,
    contact: ContactDetector,
    hole: HoleDetector,
    calib: Calibrator,
    manip: ManipulatorFsm,
    pattern: SearchPattern,
    coverage: CoverageSearch,
    state: MissionState,
    goal: Goal,
    abort: Option<Reason>,
    tightened_ok: bool,
    end: Option<MissionEnd>,
    t_state: f64,
    search_time: f64,
    search_s: f64,
    search_pass: u32,
    search_velocity: Option<[f64; 2]>,
    ref_speed: f64,
    p_ref: Vec3,
    v_ref: Vec3,
    approach_lateral: [f64; 2],
    hole_test_p0: [f64; 2],
    /// How far the attitude is turned onto the measured plate normal, 0 (level) to 1
    /// ([`Self::update_alignment`]).
    alignment: f64,
    /// The attitude `alignment` of the way onto the plate normal (`r_plate(alignment)`, level
    /// at 0), set once a period by [`Self::update_alignment`].
    r_align: Mat3,
    /// The last `r_plate`: the bits of the tilt and of `s` it was computed for, the plate's yaw
    /// and pitch of that tilt, and the attitude (`r_plate` is called every period of the
    /// alignment with the same tilt, and often the same `s`).
    plate_memo: Option<PlateMemo>,
    hole_test_amp: f64,
    hole_test_phase: f64,
    hole_test_push: f64,
    hole_test_unwind: f64,
    hole_test_tau0: Vec3,
    /// The bore's centre found by the hole test's circle: the sum of the estimated tip's (y, z)
    /// times the phase advanced with it, and the phase summed.
    hole_test_centre_sum: [f64; 2],
    hole_test_centre_phase: f64,
    /// The centre the tip is drawn to before the screw turns, once the circle is round.
    hole_centre: Option<[f64; 2]>,
    /// Time since the tip was sent to `hole_centre`, s.
    hole_centre_t: f64,
    screw_x0: f64,
    free_flight_integral: Vec3,
    f_free: Vec3,
    tau_free: Vec3,
    rotor_model: [f64; 6],
    /// `exp` of the free-flight wrench filter and of the rotor model's lag, remembered for the
    /// period's length.
    exp_free: ExpMemo,
    exp_rotor: ExpMemo,
    exp_imu_age: ExpMemo,
    last_imu_t: Option<f64>,
    // The IMU samples' age on arrival (onboard clock less the sample's time stamp), filtered, s.
    imu_age: Option<f64>,
    // The loop delay the pose controller's gains were last fitted to, s.
    loop_delay: f64,
    last_mocap_t: f64,
    contact_losses: u32,
    hole_tests_started: u32,
    hole_test_requested: bool,
    home_time: f64,
    p_des: Vec3,
    telemetry: Telemetry,
    started: bool,
    setdown: SetDown,
    setdown_out: SetDownOutput,
}

impl Autopilot {
    /// Build the onboard software; the parameters are validated first.
    pub fn new(params: OnboardParams) -> Result<Self, ParamError> {
        params.validate()?;
        let rate = params.rate_hz.0;
        let allocator = Allocator::new(params.vehicle.rotors).ok_or(ParamError {
            field: "vehicle.rotors",
            allowed: "a geometry whose allocation matrix J is full rank",
        })?;
        let m = &params.mission;
        let p_wh = Vec3::new(
            m.wall_x,
            m.plate_center[0] + m.expected_hole[0],
            m.plate_center[1] + m.expected_hole[1],
        );
        // The pattern may run to the plate's edge, where the raised border stops the tip.
        let bounds = PlateBounds {
            y_min: -m.plate_half_size - m.expected_hole[0],
            y_max: m.plate_half_size - m.expected_hole[0],
            z_min: -m.plate_half_size - m.expected_hole[1],
            z_max: m.plate_half_size - m.expected_hole[1],
        };
        let hover = params.vehicle.mass * GRAVITY
            / (6.0 * libm::cos(params.vehicle.rotors.tilt_deg.to_radians()));
        let hover_speed = libm::sqrt(hover / params.vehicle.rotors.thrust_coefficient);
        let g = &params.control;
        let configured = Configured {
            contact_threshold: params.contact.threshold,
            // The hole detector's envelope spans what a sliding tip covers in its window
            // (`hole.window_s`: 1 cm at the search's speed); the coverage search slows down
            // for a tight hole or a deep catch (`CoverageParams::for_clearance`), and the
            // envelope with it, or a
            // tip sliding at 1 cm/s reads half blocked and starts hole tests on bare plate
            // (measured at 0.4 mm: 2.3 rejected hole tests per flight).
            hole_envelope: if params.search.pattern == PatternKind::Coverage {
                params.hole.envelope0 * params.search.coverage.speed_scale()
            } else {
                params.hole.envelope0
            },
            hole_threshold: params.hole.threshold,
            hole_window: params.hole.window_s,
            near_miss_drop: params.search.coverage.near_miss_drop,
            hole_test_force: m.contact_force,
            search_force: m.search_contact_force,
            leash: params.search.max_lag,
            max_lead: params.search.coverage.max_lead,
            lateral_gain: g.kp_position[1].min(g.kp_position[2]),
            fling_per_mu: params.search.coverage.catch_depth
                * crate::calibration::fling_mass_ratio(
                    params.vehicle.mass,
                    params.vehicle.inertia,
                    params.vehicle.p_bt,
                ),
            bore_play: 2.0 * params.search.coverage.capture_radius,
        };
        Ok(Self {
            dt: 1.0 / rate,
            nominal_dt: 1.0 / rate,
            last_step_t: None,
            allocator,
            inertia: diag3(params.vehicle.inertia),
            p_bt: v3(params.vehicle.p_bt),
            p_wh,
            ekf: Ekf::new(params.ekf),
            wrench: WrenchEstimator::new(params.wrench),
            pose: PoseController::new(params.control),
            admittance: Admittance::new(params.admittance),
            contact: ContactDetector::new(params.contact),
            hole: HoleDetector::new(params.hole),
            calib: Calibrator::new(params.calibration, configured),
            manip: ManipulatorFsm::new(params.manipulator),
            pattern: SearchPattern::new(params.search, bounds),
            coverage: {
                let mut c =
                    CoverageSearch::new(params.search.coverage, &params.search.prior, bounds);
                c.set_set_downs(params.search.set_down.enabled);
                c
            },
            setdown: SetDown::new(params.search.set_down),
            setdown_out: SetDownOutput::default(),
            state: MissionState::TrajectoryTracking,
            goal: Goal::Approach,
            abort: None,
            tightened_ok: false,
            end: None,
            t_state: 0.0,
            search_time: 0.0,
            search_s: 0.0,
            search_pass: 0,
            search_velocity: None,
            ref_speed: 0.0,
            p_ref: Vec3::new(m.home_distance, 0.0, 0.0),
            v_ref: Vec3::zeros(),
            approach_lateral: [0.0, 0.0],
            hole_test_p0: [0.0, 0.0],
            alignment: 0.0,
            r_align: Mat3::identity(),
            plate_memo: None,
            hole_test_amp: 0.0,
            hole_test_phase: 0.0,
            hole_test_push: 0.0,
            hole_test_unwind: 0.0,
            hole_test_tau0: Vec3::zeros(),
            hole_test_centre_sum: [0.0, 0.0],
            hole_test_centre_phase: 0.0,
            hole_centre: None,
            hole_centre_t: 0.0,
            screw_x0: 0.0,
            free_flight_integral: Vec3::zeros(),
            f_free: Vec3::zeros(),
            tau_free: Vec3::zeros(),
            rotor_model: [hover_speed; 6],
            exp_free: ExpMemo::new(),
            exp_rotor: ExpMemo::new(),
            exp_imu_age: ExpMemo::new(),
            last_imu_t: None,
            imu_age: None,
            loop_delay: f64::NAN,
            last_mocap_t: 0.0,
            contact_losses: 0,
            hole_tests_started: 0,
            hole_test_requested: false,
            home_time: 0.0,
            p_des: Vec3::new(m.home_distance, 0.0, 0.0),
            telemetry: Telemetry::default(),
            started: false,
            params,
        })
    }

    /// The last control period's length, s (the nominal `1 / onboard.rate_hz` before the first
    /// step).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The nominal control period, `1 / onboard.rate_hz`, s.
    pub fn nominal_dt(&self) -> f64 {
        self.nominal_dt
    }

    /// The length of the control period that ends at onboard time `t`: the time since the last
    /// step, so that every filter, integrator, timer and window runs on the time that passed
    /// whatever rate and jitter the samples come with (PX4 v1.17 forwards its 250 Hz IMU over
    /// DDS at 100 Hz, 8 and 12 ms apart). The first period is the nominal one; an interval within
    /// one part per million of the nominal period is the nominal period (time stamps in us or
    /// sums of floating-point steps round it); a clock that stands still or runs backwards, or is
    /// not finite, gives 0 (nothing integrates); a gap is bounded to [`MAX_PERIODS`] nominal
    /// periods, so that one late sample cannot make an integrator leap.
    fn period_of(&mut self, t: f64) -> f64 {
        if !t.is_finite() {
            return 0.0;
        }
        let raw = match self.last_step_t.replace(t) {
            None => return self.nominal_dt,
            Some(t0) => t - t0,
        };
        if !(raw > 0.0) {
            return 0.0;
        }
        if (raw - self.nominal_dt).abs() <= 1e-6 * self.nominal_dt {
            return self.nominal_dt;
        }
        raw.min(MAX_PERIODS * self.nominal_dt)
    }

    /// The loop delay the pose controller's gains are fitted to, s (NaN before the first
    /// estimate): the IMU samples' age on arrival (filtered), `vehicle.actuation_delay_s`, and
    /// half the nominal period for the command's zero-order hold.
    pub fn loop_delay(&self) -> f64 {
        self.loop_delay
    }

    /// The pose controller (its gains' delay scales).
    pub fn pose_controller(&self) -> &PoseController {
        &self.pose
    }

    /// Refit the pose controller's gains (`crate::control::delay`) when the loop delay has
    /// moved by more than [`DELAY_REFIT_S`] since they were last fitted.
    fn fit_gains_to_delay(&mut self) {
        let v = &self.params.vehicle;
        let delay = self.imu_age.unwrap_or(0.0) + v.actuation_delay_s + 0.5 * self.nominal_dt;
        if (delay - self.loop_delay).abs() > DELAY_REFIT_S || self.loop_delay.is_nan() {
            self.pose
                .set_loop_delay(delay, v.mass, v.inertia, v.rotor_time_constant);
            self.loop_delay = delay;
        }
    }

    /// Parameters in use.
    pub fn params(&self) -> &OnboardParams {
        &self.params
    }

    /// Mission state.
    pub fn state(&self) -> MissionState {
        self.state
    }

    /// Signals of the last step.
    pub fn telemetry(&self) -> &Telemetry {
        &self.telemetry
    }

    /// Origin of H in W (the expected hole on the believed wall), m.
    pub fn p_wh(&self) -> Vec3 {
        self.p_wh
    }

    /// The search pattern (for plotting the desired path).
    pub fn pattern(&self) -> &SearchPattern {
        &self.pattern
    }

    /// Command the search from outside (`mission::external`): from the next control period of
    /// Search Pattern on, the TCP's lateral reference moves at `v` (y, z in H, m/s; bounded to
    /// +-[`crate::MAX_SEARCH_VELOCITY`] per axis, non-finite taken as 0) instead of following the
    /// search pattern; `None` gives the search back to the pattern. The rest of the mission is
    /// unchanged: a learned search policy plugs in here.
    pub fn set_search_velocity(&mut self, v: Option<[f64; 2]>) {
        self.search_velocity = v.map(crate::mission::external::sanitise);
    }

    /// Time spent in Search Pattern and Hole Test so far, s: what `mission.search_time_limit_s`
    /// limits (the guards end the search once it reaches the limit).
    pub fn search_time(&self) -> f64 {
        self.search_time
    }

    /// Ask for a hole test from outside (an operator, a learned search policy): in Search
    /// Pattern with contact, the next control period enters the Hole Test as if the hole
    /// detector had fired; the test itself, and what follows it, are the onboard software's. The
    /// request is dropped once taken, and in any other state.
    pub fn request_hole_test(&mut self) {
        self.hole_test_requested = self.state == MissionState::SearchPattern;
    }

    /// The set-downs after a near miss.
    pub fn set_down(&self) -> &SetDown {
        &self.setdown
    }

    /// The coverage search (its map of where the hole may still be).
    pub fn coverage(&self) -> &CoverageSearch {
        &self.coverage
    }

    /// The pose estimator.
    pub fn ekf(&self) -> &Ekf {
        &self.ekf
    }

    /// What the calibration stage has measured and the thresholds it chose.
    pub fn calibration(&self) -> &Calibration {
        self.calib.output()
    }

    fn r_level() -> Mat3 {
        Mat3::identity()
    }

    /// The attitude that puts the screw's axis (body x) on the measured plate's normal
    /// (`Calibration::plate_tilt_deg`), `s` (0-1) of the way from level; level while the tilt is
    /// not measured or `mission.align_to_plate` is off. The plate's surface `x = a + b y + c z`
    /// has its normal along `(1, -b, -c)`: a yaw `psi = atan(-b)` then a pitch
    /// `theta = atan(c cos psi)` turn body x onto it (`R = Rz(psi) Ry(theta)`, whose first
    /// column is `(cos psi cos theta, sin psi cos theta, -sin theta)`).
    fn r_plate(&mut self, s: f64) -> Mat3 {
        let tilt = match self.calib.output().plate_tilt_deg {
            Some(t) if self.params.mission.align_to_plate => t,
            _ => return Self::r_level(),
        };
        let s = s.clamp(0.0, 1.0);
        let tilt_bits = [tilt[0].to_bits(), tilt[1].to_bits()];
        let (psi, theta) = match self.plate_memo {
            Some(m) if m.tilt_bits == tilt_bits => {
                if m.s_bits == s.to_bits() {
                    return m.r;
                }
                (m.psi, m.theta)
            }
            _ => {
                let b = libm::tan(tilt[0].to_radians());
                let c = libm::tan(tilt[1].to_radians());
                let psi = libm::atan(-b);
                (psi, libm::atan(c * libm::cos(psi)))
            }
        };
        let rz = Quat::from_scaled_axis(Vec3::new(0.0, 0.0, psi * s));
        let ry = Quat::from_scaled_axis(Vec3::new(0.0, theta * s, 0.0));
        let r = *(rz * ry).to_rotation_matrix().matrix();
        self.plate_memo = Some(PlateMemo {
            tilt_bits,
            s_bits: s.to_bits(),
            psi,
            theta,
            r,
        });
        r
    }

    /// Step the alignment towards its target in the present state: ramped in over the hole
    /// test's ramp, held through the screwing and the detaching, and out of those states turned
    /// back to level at the same rate (after the detaching, after a failed hole test) rather than
    /// at once: a step of the plate's tilt in the desired attitude kicks the free vehicle's yaw
    /// by about the tilt (0.3 deg in the simulated Fig. 8 before the ramp).
    fn update_alignment(&mut self) {
        let target = self.alignment_target();
        let ramp = self.params.mission.hole_test_ramp_s;
        self.alignment = if target >= self.alignment || !(ramp > 0.0) {
            target
        } else {
            (self.alignment - self.dt / ramp).max(target)
        };
        self.r_align = if self.alignment > 0.0 {
            self.r_plate(self.alignment)
        } else {
            Self::r_level()
        };
    }

    /// The alignment the present state asks for.
    fn alignment_target(&self) -> f64 {
        match self.state {
            MissionState::HoleTest => {
                let ramp = self.params.mission.hole_test_ramp_s;
                if ramp > 0.0 {
                    (self.t_state / ramp).min(1.0)
                } else {
                    1.0
                }
            }
            MissionState::Screwing | MissionState::Detaching => 1.0,
            _ => 0.0,
        }
    }

    /// One control period: the stages below in the order of the data flow (ARCHITECTURE.md).
    ///
    /// 1. `estimate_state`: EKF; without a valid estimate, hover.
    /// 2. `estimate_wrench`: Eqs. (8)-(10) less the free-flight wrench.
    /// 3. `calibrate`: measure noise and friction, set the thresholds (`crate::calibration`).
    /// 4. `detect`: contact (14)-(18) and hole (19)-(21) detectors.
    /// 5. `apply_guards`: Fig. 4's transitions and the servo command.
    /// 6. `references`: the TCP reference and desired attitude of the state.
    /// 7. `admittance`: Eqs. (11)-(13) on the reference.
    /// 8. `leash`: the lateral push on a held tip bounded.
    /// 9. `pose_control`: Eqs. (2)-(7) with this crate's feed-forward.
    /// 10. `allocate`: rotor speeds, and the rotor model the wrench estimator reads.
    pub fn step(&mut self, inp: &Inputs) -> Outputs {
        let t = inp.t;
        self.dt = self.period_of(t);
        let Some(est) = self.estimate_state(inp) else {
            return self.hover_outputs();
        };
        self.fit_gains_to_delay();
        let wrench = self.estimate_wrench(&est);
        let calibration_changed = self.calibrate(inp, &est, &wrench);
        let det = self.detect(&est, &wrench);
        let (transition, servo) = self.apply_guards(t, &est, &det, &inp.servo);
        self.update_alignment();
        let r_des = self.references(&est, &wrench);
        let p_des_h = self.admittance(&wrench, &est);
        let p_des_h = self.leash(p_des_h, &est);
        let v_des_h = if self.setdown_out.normal_setpoint.is_some() {
            // The force control is held while a set-down lifts the tip (`admittance`).
            self.v_ref
        } else {
            self.v_ref + self.admittance.rate()
        };
        self.p_des = p_des_h;
        let out = self.pose_control(&est, &wrench, &p_des_h, &v_des_h, &r_des);
        let speeds = self.allocate(&out, &est);
        self.check_mission_end();

        // Field by field, in place: the calibration's record (most of the telemetry's size) is
        // copied only when it may have changed.
        let q = self.ekf.attitude();
        let in_hole_test = self.state == MissionState::HoleTest;
        let hole_test_tilt = if in_hole_test {
            self.hole_test_amp
        } else {
            0.0
        };
        let hole_test_push = if in_hole_test {
            self.hole_test_push
        } else {
            0.0
        };
        let hole_centre = if self.centring() {
            self.hole_centre
        } else {
            None
        };
        let f_coup = self.admittance.coupling_force();
        let set_down = self.setdown.phase();
        let f_des = self.desired_contact_force();
        let tel = &mut self.telemetry;
        tel.t = t;
        tel.p_ht = est.p_ht;
        tel.p_ht_des = p_des_h;
        tel.p_ht_ref = self.p_ref;
        tel.p_wb = est.p_wb;
        tel.q_wb = [q.w, q.i, q.j, q.k];
        tel.f_ext_w = wrench.f_ext;
        tel.f_contact_w = wrench.f_contact;
        tel.tau_ext_b = wrench.tau_ext;
        tel.tau_cmd_b = out.tau_b;
        tel.f_cmd_w = out.f_w;
        tel.attitude_error = attitude_error(&est.r_wb, &r_des);
        tel.contact = det.contact;
        tel.hole = det.hole;
        tel.f_coup = f_coup;
        tel.search_pass = self.search_pass;
        tel.rotor_speeds = speeds;
        if calibration_changed {
            tel.calibration = *self.calib.output();
        }
        tel.hole_test_tilt = hole_test_tilt;
        tel.hole_test_push = hole_test_push;
        tel.hole_centre = hole_centre;
        tel.tcp_lateral_speed = est.tcp_lateral_speed;
        tel.set_down = set_down;
        tel.f_des = f_des;
        Outputs {
            rotor_speeds: speeds,
            servo,
            state: self.state,
            transition,
            end: self.end,
        }
    }

    /// Stage 1, estimation: feed the EKF this period's IMU sample and motion-capture pose, and
    /// return the estimate with the TCP in H. `None` while the EKF has no fix or its estimate is
    /// not finite (it is then re-initialised from the next pose): the caller holds a hover.
    fn estimate_state(&mut self, inp: &Inputs) -> Option<Estimate> {
        let t = inp.t;
        if let Some(imu) = inp.imu {
            let dti = match self.last_imu_t {
                Some(t0) => imu.t - t0,
                None => self.nominal_dt,
            };
            self.ekf.predict(imu.t, dti, &imu.accel_b, &imu.gyro_b);
            self.last_imu_t = Some(imu.t);
            let age = t - imu.t;
            if age.is_finite() {
                let age = age.clamp(0.0, MAX_IMU_AGE_S);
                let a = 1.0 - self.exp_imu_age.exp(-self.dt / IMU_AGE_FILTER_S);
                self.imu_age = Some(self.imu_age.map_or(age, |e| e + a * (age - e)));
            }
        }
        if let Some(m) = inp.mocap
            && self.ekf.update_mocap(m.t_capture, &m.p_wb, &m.q_wb)
        {
            self.last_mocap_t = t;
        }
        if !self.started {
            self.last_mocap_t = t;
            self.started = true;
        }
        let est_ok = self.ekf.initialised()
            && all_finite(&self.ekf.position())
            && all_finite(&self.ekf.velocity())
            && all_finite(&self.ekf.angular_velocity());
        if !est_ok {
            if self.ekf.initialised() {
                self.ekf.reset();
            }
            return None;
        }
        let p_wb = self.ekf.position();
        let v_wb = self.ekf.velocity();
        let r_wb = self.ekf.rotation();
        let omega_b = self.ekf.angular_velocity();
        let p_ht = p_wb + r_wb * self.p_bt - self.p_wh;
        let v_t = v_wb + r_wb * omega_b.cross(&self.p_bt);
        Some(Estimate {
            p_wb,
            v_wb,
            r_wb,
            omega_b,
            p_ht,
            tcp_lateral_speed: libm::hypot(v_t.y, v_t.z),
            v_ht_lateral: [v_t.y, v_t.z],
        })
    }

    /// Stage 2, external wrench and the free-flight wrench: the estimator (8)-(10) driven by the
    /// rotor model (commanded speeds through the rotor lag), and the contact wrench, which is
    /// the estimate less the external wrench of free flight (wind, a weak rotor, a cable) learnt
    /// while clear of the wall.
    fn estimate_wrench(&mut self, est: &Estimate) -> WrenchEstimate {
        let dt = self.dt;
        let w_act = self.allocator.wrench_of(&self.rotor_model);
        let f_act_b = Vec3::new(w_act[0], w_act[1], w_act[2]);
        let tau_act_b = Vec3::new(w_act[3], w_act[4], w_act[5]);
        let m = self.params.vehicle.mass;
        self.wrench.step(
            dt,
            &self.inertia,
            &WrenchInput {
                m_specific_force_w: est.r_wb * self.ekf.specific_force() * m,
                f_act_w: est.r_wb * f_act_b,
                tau_act_b,
                omega_b: est.omega_b,
            },
        );
        let f_ext = self.wrench.force();
        let tau_ext = self.wrench.torque();
        let near_wall =
            self.goal == Goal::Approach && self.p_ref.x < self.params.mission.creep_distance;
        if self.state == MissionState::TrajectoryTracking && !near_wall {
            let a = 1.0 - self.exp_free.exp(-dt / FREE_WRENCH_FILTER_S);
            self.f_free += (f_ext - self.f_free) * a;
            self.tau_free += (tau_ext - self.tau_free) * a;
        }
        WrenchEstimate {
            f_ext,
            tau_ext,
            f_contact: f_ext - self.f_free,
            tau_contact: tau_ext - self.tau_free,
            near_wall,
        }
    }

    /// Stage 3, calibration (`crate::calibration`): measure the wrench estimate's noise in hover
    /// and on the plate and the friction while the tip slides, choose the thresholds from them,
    /// and hand them to the detectors and the search (the hole test and the leash read them
    /// from the calibration's output). The contact confidence it measures in hover is the
    /// previous period's. Returns whether the calibration's output may have changed
    /// (`Calibrator::step`): the thresholds are handed on, and the telemetry's copy renewed, only
    /// then.
    fn calibrate(&mut self, inp: &Inputs, est: &Estimate, wrench: &WrenchEstimate) -> bool {
        let m = &self.params.mission;
        let inset = self.params.search.coverage.stop_inset + NEAR_STOP;
        let lim_y = m.plate_half_size - inset;
        let lim_z = m.plate_half_size - inset;
        let (py, pz) = (
            est.p_ht.y + m.expected_hole[0],
            est.p_ht.z + m.expected_hole[1],
        );
        let speed = if self.params.search.pattern == PatternKind::Coverage {
            // As flown: scaled to the hole's clearance and catch depth
            // (`CoverageParams::for_clearance`).
            self.coverage.params().speed
        } else {
            self.params.search.speed
        };
        let hover = self.state == MissionState::TrajectoryTracking
            && self.goal == Goal::Approach
            && !wrench.near_wall
            && self.contact_losses == 0
            && self.hole_tests_started == 0;
        let changed = self.calib.step(
            self.dt,
            &CalibrationInput {
                hover,
                contact_state: self.state == MissionState::Contact,
                sliding: self.sliding(self.contact.output().in_contact),
                t_state: self.t_state,
                f_contact: wrench.f_contact,
                alpha_c: self.contact.output().confidence,
                p_lateral: [est.p_ht.y, est.p_ht.z],
                p_depth: est.p_ht.x,
                v_lateral: est.v_ht_lateral,
                search_speed: speed,
                near_stop: py.abs() > lim_y || pz.abs() > lim_z,
                hole_test_at: (self.hole_tests_started > 0).then_some(self.hole_test_p0),
                force_filter_s: 1.0 / self.params.wrench.k_force[1].max(1e-3),
                imu: inp.imu.map(|i| (i.t, i.accel_b, i.gyro_b)),
                pose: inp.mocap.map(|m| (m.t_capture, m.p_wb, m.q_wb)),
            },
        );
        let out = self.calib.output();
        if hover && out.estimator_noise_set {
            // The estimator weighs the IMU against the motion capture by the noise measured in
            // hover (`calibration::sensors`), at least a quarter of the configured; the
            // measurement, and so the noise handed over, changes only in hover.
            let e = self.params.ekf;
            let pick =
                |m: Option<f64>, c: f64| m.filter(|v| v.is_finite()).unwrap_or(c).max(0.25 * c);
            self.ekf.set_noise(
                pick(out.accel_noise, e.accel_noise),
                pick(out.gyro_noise, e.gyro_noise),
                pick(out.mocap_position_noise, e.mocap_position_noise),
                pick(out.mocap_attitude_noise, e.mocap_attitude_noise),
            );
        }
        if changed {
            // The setters only store the value: an unchanged output is already in place.
            self.contact.set_threshold(out.contact_threshold);
            self.hole.set_envelope0(out.hole_envelope_m);
            self.hole.set_window(out.hole_window_s);
            self.coverage.set_near_miss_drop(out.near_miss_drop_n);
            self.coverage.set_max_lead(out.search_lead_m);
        }
        changed
    }

    /// Stage 4, detection: the contact detector (14)-(18) on the contact force along the normal,
    /// the hole detector (19)-(21) on the TCP's lateral motion and the learnt wall.
    fn detect(&mut self, est: &Estimate, wrench: &WrenchEstimate) -> Detections {
        let dt = self.dt;
        let contact = self.contact.step(
            dt,
            &ContactInput {
                p_tcp_x: est.p_ht.x,
                p_tcp_des_x: self.p_des.x,
                v_tcp_des_x: self.v_ref.x,
                f_x: wrench.f_contact.x,
                // Sec. VI-B: the tip sinking into the bore is not a position error.
                use_position_error: !matches!(
                    self.state,
                    MissionState::Screwing | MissionState::Detaching
                ),
            },
        );
        let hole = self.hole.step(
            dt,
            &HoleInput {
                p_tcp: [est.p_ht.x, est.p_ht.y, est.p_ht.z],
                lateral_speed: est.tcp_lateral_speed,
                contact_time: if contact.in_contact {
                    Some(contact.contact_time)
                } else {
                    None
                },
                learn_wall: self.state == MissionState::SearchPattern && !self.setdown.active(),
            },
        );
        let hole = if self.setdown.active() {
            // A set-down holds the tip still on purpose: its depth decides (`mission::setdown`).
            self.hole.reset_window();
            self.hole.output()
        } else {
            hole
        };
        // The coverage search's near-miss detector feels the normal force while the tip slides.
        self.coverage.feel(
            dt,
            wrench.f_contact.x,
            [est.p_ht.y, est.p_ht.z],
            self.sliding(contact.in_contact) && self.params.search.pattern == PatternKind::Coverage,
        );
        Detections { contact, hole }
    }

    /// Stage 5, the guards of Fig. 4: step the manipulator, take at most one transition of the
    /// state machine (`guard`, `enter`), and return it with the
    /// servo command (torque off outside Screwing).
    fn apply_guards(
        &mut self,
        t: f64,
        est: &Estimate,
        det: &Detections,
        servo: &ServoFeedback,
    ) -> (Option<Transition>, ServoCommand) {
        let dt = self.dt;
        let (mut servo_cmd, tightened) = self.manip.step(dt, servo);
        self.t_state += dt;
        if matches!(
            self.state,
            MissionState::SearchPattern | MissionState::HoleTest
        ) {
            self.search_time += dt;
        }
        let mocap_lost = t - self.last_mocap_t > self.params.mission.mocap_timeout_s;
        let next = self.guard(
            &det.contact,
            &det.hole,
            &est.p_ht,
            servo,
            tightened,
            mocap_lost,
        );
        let mut transition = None;
        if let Some((to, reason)) = next {
            transition = Some(Transition {
                t,
                from: self.state,
                to,
                reason,
            });
            self.enter(to, reason, &est.p_ht, servo);
        }
        // The coverage map learns from every stretch the tip slides in the search (negative
        // evidence); leaving the search drops the stretches not yet confirmed.
        self.coverage.observe(
            [est.p_ht.y, est.p_ht.z],
            est.v_ht_lateral,
            self.sliding(det.contact.in_contact),
        );
        if self.state != MissionState::Screwing
            && self.manip.state() != crate::mission::ManipulatorState::Idle
        {
            self.manip.stop();
            servo_cmd = ServoCommand::default();
        }
        if self.state == MissionState::Screwing && transition.is_some() {
            // Started this step.
            servo_cmd = self.manip.step(0.0, servo).0;
        }
        (transition, servo_cmd)
    }

    /// Stage 6, references: move the TCP reference `p_ref` / `v_ref` (in H) as the state asks
    /// (approach and home with a trapezoidal profile, the search pattern, held in the hole test)
    /// and return the desired attitude R_WB,des (level, or the hole test's tilt of Sec. IV-D).
    fn references(&mut self, est: &Estimate, wrench: &WrenchEstimate) -> Mat3 {
        let dt = self.dt;
        let mp = self.params.mission;
        // Level, or on the way back to level from the plate's normal (`update_alignment`).
        let mut r_des = self.r_align;
        self.setdown_out = SetDownOutput::default();
        match self.state {
            MissionState::TrajectoryTracking => {
                let target = match self.goal {
                    Goal::Approach => Vec3::new(
                        -mp.approach_overshoot,
                        self.approach_lateral[0],
                        self.approach_lateral[1],
                    ),
                    Goal::Home => Vec3::new(mp.home_distance, 0.0, 0.0),
                };
                let vmax = match self.goal {
                    Goal::Approach => self.approach_speed_limit(),
                    Goal::Home => mp.cruise_speed,
                };
                self.track_towards(&target, vmax, dt);
                if self.goal == Goal::Home {
                    let at_home =
                        (est.p_ht - target).norm() < mp.home_tolerance && est.v_wb.norm() < 0.05;
                    self.home_time = if at_home { self.home_time + dt } else { 0.0 };
                }
            }
            MissionState::SearchPattern if self.search_velocity.is_some() => {
                // Steered from outside: a near miss is the steering's business.
                self.coverage.take_near_miss();
                let v_cmd = self.search_velocity.unwrap_or_default();
                let bounds = crate::mission::external::plate_bounds(&self.params.mission);
                let (p, v) = crate::mission::external::step(
                    [self.p_ref.y, self.p_ref.z],
                    v_cmd,
                    dt,
                    &bounds,
                );
                self.p_ref.y = p[0];
                self.p_ref.z = p[1];
                self.v_ref = Vec3::new(0.0, v[0], v[1]);
            }
            MissionState::SearchPattern
                if self.setdown.active() || self.coverage.near_miss_pending() =>
            {
                if let Some((p, u)) = self.coverage.take_near_miss() {
                    let x_surface = if self.hole.wall_valid() {
                        self.hole.output().wall_x
                    } else {
                        est.p_ht.x
                    };
                    self.setdown.start(
                        p,
                        u,
                        self.coverage.params().capture_radius,
                        [est.p_ht.x, est.p_ht.y, est.p_ht.z],
                        x_surface,
                        self.p_des.x,
                    );
                }
                let out = self.setdown.step(
                    dt,
                    &SetDownInput {
                        p_tcp: [est.p_ht.x, est.p_ht.y, est.p_ht.z],
                        v_lateral: est.v_ht_lateral,
                    },
                );
                self.setdown_out = out;
                self.p_ref.y = out.p_lateral[0];
                self.p_ref.z = out.p_lateral[1];
                self.v_ref = Vec3::zeros();
            }
            MissionState::SearchPattern => {
                let pt = if self.params.search.pattern == PatternKind::Coverage {
                    self.coverage.next(dt, [est.p_ht.y, est.p_ht.z])
                } else {
                    self.search_s += self.pattern.params().speed * dt;
                    self.pattern.at(self.search_s)
                };
                self.search_pass = pt.pass;
                self.p_ref.y = pt.p[0];
                self.p_ref.z = pt.p[1];
                self.v_ref = Vec3::new(0.0, pt.v[0], pt.v[1]);
            }
            MissionState::HoleTest => {
                let ramp = if mp.hole_test_ramp_s > 0.0 {
                    (self.t_state / mp.hole_test_ramp_s).min(1.0)
                } else {
                    1.0
                };
                // Tilting about (0, cos phi, sin phi) pushes the tip along (-sin phi, cos phi)
                // (y, z in H): the wall's reaction on the vehicle is against it.
                let phi = self.hole_test_phase;
                let u = [-libm::sin(phi), libm::cos(phi)];
                let push = -(wrench.f_contact.y * u[0] + wrench.f_contact.z * u[1]);
                self.hole_test_push = if push.is_finite() { push } else { 0.0 };
                let amp = match mp.hole_test {
                    HoleTestKind::Paper => {
                        self.hole_test_phase = core::f64::consts::TAU
                            * (self.t_state - mp.hole_test_ramp_s).max(0.0)
                            / mp.hole_test_circle_s;
                        mp.hole_test_deg.to_radians() * ramp
                    }
                    HoleTestKind::Friction => {
                        // The paper's ramp first; then the tilt grows while the push is short
                        // of the calibration's, and the circle advances only while it is
                        // reached: every direction is probed with at least that push. Once
                        // round, the attitude integral wound up against the held tip is given
                        // back and the tilt ramps down to level (in `hole_test_ramp_s`), so the
                        // screw starts on the hole's axis, not tilted against it.
                        let base = mp.hole_test_deg.to_radians();
                        if self.hole_test_phase >= core::f64::consts::TAU {
                            if self.hole_test_unwind <= 0.0 {
                                self.hole_test_unwind = self.hole_test_amp.max(1e-9);
                                self.pose.set_integral_torque(self.hole_test_tau0);
                                let w = self.hole_test_centre_phase;
                                let c = [
                                    self.hole_test_centre_sum[0] / w,
                                    self.hole_test_centre_sum[1] / w,
                                ];
                                if mp.hole_centring
                                    && w > 0.0
                                    && c[0].is_finite()
                                    && c[1].is_finite()
                                {
                                    self.hole_centre = Some(c);
                                }
                            }
                            let rate = if mp.hole_test_ramp_s > 0.0 {
                                self.hole_test_unwind / mp.hole_test_ramp_s
                            } else {
                                f64::INFINITY
                            };
                            let unwinding = self.hole_test_amp > 0.0;
                            self.hole_test_amp = (self.hole_test_amp - rate * dt).max(0.0);
                            if let Some(c) = self.hole_centre {
                                self.centre_step(c, est, unwinding, dt);
                            }
                        } else if ramp < 1.0 {
                            self.hole_test_amp = base * ramp;
                        } else if self.hole_test_push >= self.calib.output().hole_test_push_n {
                            let dphi = core::f64::consts::TAU * dt / mp.hole_test_circle_s;
                            self.hole_test_phase += dphi;
                            // Pushed round the bore, the held tip traces its wall: the mean of
                            // the traced circle over the phase is the bore's centre.
                            self.hole_test_centre_sum[0] += est.p_ht.y * dphi;
                            self.hole_test_centre_sum[1] += est.p_ht.z * dphi;
                            self.hole_test_centre_phase += dphi;
                        } else {
                            self.hole_test_amp = (self.hole_test_amp
                                + mp.hole_test_rate_deg_s.to_radians() * dt)
                                .min(mp.hole_test_max_deg.to_radians());
                        }
                        self.hole_test_amp
                    }
                };
                if mp.hole_test == HoleTestKind::Paper {
                    self.hole_test_amp = amp;
                }
                let phi = self.hole_test_phase;
                let axis = Vec3::new(0.0, libm::cos(phi), libm::sin(phi));
                r_des = self.r_align
                    * *Quat::from_scaled_axis(axis * amp)
                        .to_rotation_matrix()
                        .matrix();
                self.v_ref = Vec3::zeros();
            }
            MissionState::Screwing | MissionState::Detaching => {
                // `alignment` is 1 here (`alignment_target`).
                r_des = self.r_align;
                self.v_ref = Vec3::zeros();
            }
            _ => {
                self.v_ref = Vec3::zeros();
            }
        }
        r_des
    }

    /// Draw the tip held in the bore to the bore's centre `c` (H, y z) found by the hole
    /// test's circle, once the tilt is unwound. The tip rests on the bore's floor with the
    /// contact force, so stiction holds it until the pull exceeds it; through the soft attitude
    /// of the hole test the body's position error pulls the pinned tip with only ~25 N/m. So
    /// the tip is slid as in the search (the TCP lever and the sliding gains,
    /// [`Self::centring`]): the reference moves at `centre_speed` from the tip towards a point
    /// the calibration's leash beyond the centre, and stops on the tip as soon as the tip is
    /// within `centre_tolerance` of the centre (the slow slide stops within a fraction of a
    /// millimetre on the floor's friction).
    fn centre_step(&mut self, c: [f64; 2], est: &Estimate, unwinding: bool, dt: f64) {
        let mp = self.params.mission;
        let p = [est.p_ht.y, est.p_ht.z];
        if unwinding || self.hole_centre_t <= 0.0 {
            self.p_ref.y = p[0];
            self.p_ref.z = p[1];
        }
        if unwinding {
            return;
        }
        self.hole_centre_t += dt;
        let e = [c[0] - p[0], c[1] - p[1]];
        let d = libm::hypot(e[0], e[1]);
        if d <= mp.centre_tolerance || !(d.is_finite()) {
            self.p_ref.y = p[0];
            self.p_ref.z = p[1];
            return;
        }
        let lead = self.calib.output().leash_m;
        let target = [c[0] + e[0] / d * lead, c[1] + e[1] / d * lead];
        let (ty, tz) = (target[0] - self.p_ref.y, target[1] - self.p_ref.z);
        let dist = libm::hypot(ty, tz);
        let step = (mp.centre_speed * dt).min(dist);
        if dist > 1e-12 {
            self.p_ref.y += ty / dist * step;
            self.p_ref.z += tz / dist * step;
        }
    }

    /// Whether the tip slides on the plate in the search: Search Pattern, contact detected
    /// (`in_contact`), and no set-down lifting it or holding it still.
    fn sliding(&self, in_contact: bool) -> bool {
        self.state == MissionState::SearchPattern && in_contact && !self.setdown.active()
    }

    /// Whether the tip is being drawn to the bore's centre (the hole test's tilt unwound, the
    /// centre found): the tip slides as in the search.
    fn centring(&self) -> bool {
        self.state == MissionState::HoleTest
            && self.hole_centre.is_some()
            && self.hole_centre_t > 0.0
    }

    /// The contact force the admittance filter tracks now, N
    /// (`MissionParams::desired_contact_force`: in the search, `contact_force` until the hole
    /// detector's depth veto is armed, `HoleDetector::wall_travelled`).
    fn desired_contact_force(&self) -> Option<f64> {
        self.params
            .mission
            .desired_contact_force(self.state, self.hole.wall_travelled())
    }

    /// Stage 7, admittance (11)-(13): force control on the normal in every contact state (the
    /// detach force while detaching), wrench coupling while screwing and detaching; returns the
    /// desired TCP in H, `p_ref + dp_f` (the sign departs from Eq. (12), see admittance.rs).
    fn admittance(&mut self, wrench: &WrenchEstimate, est: &Estimate) -> Vec3 {
        if let Some(x) = self.setdown_out.normal_setpoint {
            // A set-down lifts the tip: the normal setpoint is the set-down's, and the filter
            // (its force integral pushing as in the search) is held until the tip is down.
            let dp = self.admittance.displacement();
            return Vec3::new(x, self.p_ref.y + dp.y, self.p_ref.z + dp.z);
        }
        let mode = AdmittanceMode {
            force_control: self.in_contact_state(),
            f_des: self.desired_contact_force().unwrap_or(0.0),
            coupling: self.params.coupling.0
                && matches!(self.state, MissionState::Screwing | MissionState::Detaching),
            compliance: true,
        };
        let dp = self.admittance.step(
            self.dt,
            &mode,
            &wrench.f_contact,
            &wrench.tau_contact,
            &est.r_wb,
        );
        self.p_ref + dp
    }

    /// Stage 8, the leash (`SearchParams::max_lag`, lengthened by the calibration to push a
    /// stuck tip past the measured stiction, `Calibration::leash_m`; `max_integral_push`): in
    /// contact, keep the lateral TCP setpoint within the leash of the estimated tip and the position integral's
    /// lateral push within `max_integral_push` of its value at contact, so a tip held by
    /// stiction, the bore or a hard stop is not pushed ever harder (it was otherwise flung off
    /// the plate). Returns the leashed setpoint; free flight passes through.
    fn leash(&mut self, mut p_des_h: Vec3, est: &Estimate) -> Vec3 {
        if self.in_contact_state() {
            let p_ht = est.p_ht;
            let lim = self.calib.output().leash_m;
            p_des_h.y = p_ht.y + (p_des_h.y - p_ht.y).clamp(-lim, lim);
            p_des_h.z = p_ht.z + (p_des_h.z - p_ht.z).clamp(-lim, lim);
            let push = self.params.search.max_integral_push;
            let mut i = self.pose.integral_force();
            let i0 = self.free_flight_integral;
            i.y = i.y.clamp(i0.y - push, i0.y + push);
            i.z = i.z.clamp(i0.z - push, i0.z + push);
            self.pose.set_integral_force(i);
        }
        p_des_h
    }

    /// Stage 9, pose control (2)-(7): the body setpoint from the TCP setpoint, the force
    /// feed-forward of the state and, in Contact and Search Pattern, the friction's pitch and yaw
    /// torque fed forward (see the module doc for both departures from Eq. (7)).
    fn pose_control(
        &mut self,
        est: &Estimate,
        wrench: &WrenchEstimate,
        p_des_h: &Vec3,
        v_des_h: &Vec3,
        r_des: &Mat3,
    ) -> PoseOutput {
        // Until the tip is to be held in the hole, the body setpoint puts the *TCP* on its
        // setpoint with the estimated attitude: a fully actuated vehicle can translate to cancel
        // the lever effect of a small attitude error on the 0.65 m shaft. From the hole test on
        // the body position is held and the tilt goes to the attitude only.
        let lever = match self.state {
            MissionState::TrajectoryTracking
            | MissionState::Contact
            | MissionState::SearchPattern => est.r_wb * self.p_bt,
            _ if self.centring() => {
                // Drawing the tip to the bore's centre slides it as the search does (the TCP on
                // its setpoint with the estimated attitude), blended in over
                // `CENTRING_BLEND_S` from the held body, so the setpoint does not jump by the
                // shaft times the attitude's error.
                let s = (self.hole_centre_t / CENTRING_BLEND_S).min(1.0);
                (est.r_wb * self.p_bt) * s + (self.r_plate(1.0) * self.p_bt) * (1.0 - s)
            }
            _ => self.r_align * self.p_bt,
        };
        let sp = PoseSetpoint {
            p_wb: self.p_wh + p_des_h - lever,
            v_wb: *v_des_h,
            r_wb: *r_des,
        };
        let f_ff = match self.state {
            MissionState::TrajectoryTracking if wrench.near_wall => {
                Vec3::new(self.f_free.x, wrench.f_ext.y, wrench.f_ext.z)
            }
            MissionState::TrajectoryTracking => wrench.f_ext,
            _ => self.f_free,
        };
        // The force controller's integral owns the normal's steady state in contact.
        let freeze = [self.in_contact_state(), false, false];
        let pose_est = PoseEstimate {
            p_wb: est.p_wb,
            v_wb: est.v_wb,
            r_wb: est.r_wb,
            omega_b: est.omega_b,
        };
        self.pose
            .set_sliding(self.state == MissionState::SearchPattern || self.centring());
        let mut out = self.pose.step(
            self.dt,
            &pose_est,
            &sp,
            self.params.vehicle.mass,
            &self.inertia,
            &f_ff,
            freeze,
        );
        if matches!(
            self.state,
            MissionState::Contact | MissionState::SearchPattern
        ) {
            // Pitch and yaw torque of the friction at the TCP, fed forward (see module doc).
            out.tau_b -= Vec3::new(0.0, wrench.tau_contact.y, wrench.tau_contact.z);
        }
        out
    }

    /// Stage 10, allocation: the wrench in B to rotor speeds (`w = J omega^2`, attitude kept
    /// before lateral force when saturating), and the rotor model (first-order lag) that the
    /// wrench estimator reads in the next period.
    fn allocate(&mut self, out: &PoseOutput, est: &Estimate) -> [f64; 6] {
        let f_b = est.r_wb.transpose() * out.f_w;
        let wrench = Vector6::new(f_b.x, f_b.y, f_b.z, out.tau_b.x, out.tau_b.y, out.tau_b.z);
        let alloc = self.allocator.allocate(&wrench);
        let a = 1.0
            - self
                .exp_rotor
                .exp(-self.dt / self.params.vehicle.rotor_time_constant);
        for (w, c) in self.rotor_model.iter_mut().zip(alloc.speeds.iter()) {
            *w += a * (c - *w);
        }
        alloc.speeds
    }

    /// The mission ends once the vehicle has held its home position for `home_hold_s`, with the
    /// first abort reason, or completed if the screw was tightened.
    fn check_mission_end(&mut self) {
        let mp = self.params.mission;
        if self.state == MissionState::TrajectoryTracking
            && self.goal == Goal::Home
            && self.home_time >= mp.home_hold_s
            && self.end.is_none()
        {
            self.end = Some(match self.abort {
                Some(r) => MissionEnd::Aborted(r),
                None if self.tightened_ok => MissionEnd::Completed,
                None => MissionEnd::Aborted(Reason::SearchTimeout),
            });
        }
    }

    /// Every state but free flight is a contact state: force control, leash, frozen normal integral.
    fn in_contact_state(&self) -> bool {
        self.state != MissionState::TrajectoryTracking
    }

    fn hover_outputs(&mut self) -> Outputs {
        let w = Vector6::new(0.0, 0.0, self.params.vehicle.mass * GRAVITY, 0.0, 0.0, 0.0);
        let alloc = self.allocator.allocate(&w);
        Outputs {
            rotor_speeds: alloc.speeds,
            servo: ServoCommand::default(),
            state: self.state,
            transition: None,
            end: self.end,
        }
    }

    /// The approach's speed limit at the reference's distance from the believed wall: cruise,
    /// then braking at the reference's deceleration so as to be down to `creep_speed` at
    /// `creep_distance` and to `touch_speed` at `touch_distance`, which the tip meets the wall
    /// with. (Before, the reference began to brake only at `creep_distance` and the vehicle, lagging
    /// it, met the wall at several cm/s: 31-41 N at first touch.)
    fn approach_speed_limit(&self) -> f64 {
        let mp = &self.params.mission;
        let d = self.p_ref.x;
        let braking = |v_end: f64, d_end: f64| {
            libm::sqrt(v_end * v_end + 2.0 * REF_ACCEL * (d - d_end).max(0.0))
        };
        let limit = if d < mp.touch_distance {
            mp.touch_speed
        } else if d < mp.creep_distance {
            mp.creep_speed
                .min(braking(mp.touch_speed, mp.touch_distance))
        } else {
            braking(mp.creep_speed, mp.creep_distance)
                .min(braking(mp.touch_speed, mp.touch_distance))
        };
        limit.min(mp.cruise_speed)
    }

    /// Move the free-flight reference towards `target` with a trapezoidal speed profile.
    fn track_towards(&mut self, target: &Vec3, vmax: f64, dt: f64) {
        const ACCEL: f64 = REF_ACCEL;
        let d = target - self.p_ref;
        let dist = d.norm();
        if dist < 1e-6 {
            self.v_ref = Vec3::zeros();
            self.ref_speed = 0.0;
            return;
        }
        let brake = libm::sqrt(2.0 * ACCEL * dist);
        let up = self.ref_speed + ACCEL * dt;
        let down = self.ref_speed - ACCEL * dt;
        self.ref_speed = up.min(vmax.max(down)).min(brake).max(0.0);
        let step = (self.ref_speed * dt).min(dist);
        let dir = d / dist;
        self.p_ref += dir * step;
        self.v_ref = dir * self.ref_speed;
    }

    #[allow(clippy::too_many_arguments)]
    fn guard(
        &mut self,
        contact: &ContactOutput,
        hole: &HoleOutput,
        p_ht: &Vec3,
        servo: &ServoFeedback,
        tightened: bool,
        mocap_lost: bool,
    ) -> Option<(MissionState, Reason)> {
        use MissionState::*;
        let mp = &self.params.mission;
        if mocap_lost && self.abort.is_none() {
            match self.state {
                TrajectoryTracking => {
                    self.abort = Some(Reason::EstimatorLost);
                    self.goal = Goal::Home;
                    return None;
                }
                Detaching => {
                    self.abort = Some(Reason::EstimatorLost);
                }
                _ => return Some((Detaching, Reason::EstimatorLost)),
            }
        }
        match self.state {
            TrajectoryTracking => (self.goal == Goal::Approach && contact.in_contact)
                .then_some((Contact, Reason::ContactDetected)),
            Contact => {
                if !contact.in_contact {
                    Some(self.contact_lost())
                } else if hole.in_hole {
                    Some((HoleTest, Reason::HoleDetected))
                } else if self.t_state >= mp.contact_settle_s {
                    Some((SearchPattern, Reason::ContactSettled))
                } else {
                    None
                }
            }
            SearchPattern => {
                if self.search_time >= mp.search_time_limit_s {
                    Some((Detaching, Reason::SearchTimeout))
                } else if self.setdown_out.sank && contact.in_contact {
                    Some((HoleTest, Reason::SetDownSank))
                } else if self.setdown.active() {
                    // Lifted on purpose: the contact is expected back when it is set down.
                    None
                } else if !contact.in_contact {
                    Some(self.contact_lost())
                } else if hole.in_hole {
                    Some((HoleTest, Reason::HoleDetected))
                } else if self.hole_test_requested {
                    Some((HoleTest, Reason::HoleTestRequested))
                } else {
                    None
                }
            }
            HoleTest => {
                let d = libm::hypot(p_ht.y - self.hole_test_p0[0], p_ht.z - self.hole_test_p0[1]);
                let failed = d > mp.hole_test_tolerance || !contact.in_contact;
                if failed && self.search_time >= mp.search_time_limit_s {
                    Some((Detaching, Reason::SearchTimeout))
                } else if failed {
                    Some((SearchPattern, Reason::HoleTestFailed))
                } else if match mp.hole_test {
                    HoleTestKind::Paper => {
                        self.t_state >= mp.hole_test_ramp_s + mp.hole_test_circle_s
                    }
                    HoleTestKind::Friction => {
                        self.hole_test_phase >= core::f64::consts::TAU
                            && self.hole_test_amp <= 0.0
                            && self.hole_centre.is_none_or(|c| {
                                self.hole_centre_t > 0.0
                                    && (libm::hypot(p_ht.y - c[0], p_ht.z - c[1])
                                        <= mp.centre_tolerance
                                        || self.hole_centre_t >= mp.centre_limit_s)
                            })
                    }
                } {
                    Some((Screwing, Reason::HoleTestPassed))
                } else if self.t_state >= mp.hole_test_limit_s && self.hole_centre.is_none() {
                    Some((SearchPattern, Reason::HoleTestTimeout))
                } else {
                    None
                }
            }
            Screwing => {
                let turns = self.manip.turned(servo) / core::f64::consts::TAU;
                let advance = self.screw_x0 - p_ht.x;
                if tightened {
                    if turns * mp.screw_pitch >= mp.min_thread_fraction * mp.screw_thread_length {
                        self.tightened_ok = true;
                        Some((Detaching, Reason::Tightened))
                    } else {
                        Some((Detaching, Reason::Jammed))
                    }
                } else if turns >= mp.no_advance_turns
                    && advance < mp.min_advance_ratio * mp.screw_pitch * turns
                {
                    Some((SearchPattern, Reason::ScrewNotAdvancing))
                } else if self.t_state >= mp.screwing_limit_s {
                    Some((Detaching, Reason::ScrewingTimeout))
                } else {
                    None
                }
            }
            Detaching => {
                let wall = if self.hole.wall_valid() {
                    hole.wall_x
                } else {
                    0.0
                };
                let free = !contact.in_contact && p_ht.x > wall + mp.detach_distance;
                (free || self.t_state >= mp.detach_limit_s)
                    .then_some((TrajectoryTracking, Reason::Detached))
            }
        }
    }

    fn contact_lost(&mut self) -> (MissionState, Reason) {
        self.contact_losses += 1;
        if self.contact_losses > self.params.mission.max_contact_losses {
            (MissionState::Detaching, Reason::ContactLostRepeatedly)
        } else {
            (MissionState::TrajectoryTracking, Reason::ContactLost)
        }
    }

    fn enter(&mut self, to: MissionState, reason: Reason, p_ht: &Vec3, servo: &ServoFeedback) {
        use MissionState::*;
        if self.state == HoleTest && self.params.mission.hole_test == HoleTestKind::Friction {
            // The tilt wound the attitude integral up against a held tip: give it back.
            self.pose.set_integral_torque(self.hole_test_tau0);
        }
        if reason.is_abort() && self.abort.is_none() {
            self.abort = Some(reason);
        }
        self.setdown.stop();
        match to {
            TrajectoryTracking => {
                // Hand the admittance displacement over to the reference: no jump in p_des.
                self.p_ref += self.admittance.displacement();
                self.admittance.reset();
                self.ref_speed = 0.0;
                if reason == Reason::Detached {
                    self.goal = Goal::Home;
                } else {
                    self.goal = Goal::Approach;
                    self.approach_lateral = [self.p_ref.y, self.p_ref.z];
                }
                self.contact.reset();
            }
            Contact => {
                self.v_ref = Vec3::zeros();
                self.free_flight_integral = self.pose.integral_force();
                self.hole.reset();
                // Switch the force loop on without a kick: its integral starts where the filter
                // is at rest with the present force estimate.
                let ap = self.params.admittance;
                let fx = self.wrench.force().x;
                let f_des = self.params.mission.contact_force;
                let dp = self.admittance.displacement().x;
                let dv = self.admittance.rate().x;
                self.admittance.prime_force_integral(
                    ap.stiffness[0] * dp + ap.damping[0] * dv - fx - ap.force_kp * (fx - f_des),
                );
            }
            SearchPattern => {
                self.hole.reset_window();
            }
            HoleTest => {
                // Hold the body where it is (Sec. IV-D), not where the pattern had got to: a
                // reference beyond a hard stop, and the integral push built up against it since
                // contact, would pin the tip in a corner and pass the test there.
                self.hole_test_p0 = [p_ht.y, p_ht.z];
                self.hole_test_amp = 0.0;
                self.hole_test_phase = 0.0;
                self.hole_test_push = 0.0;
                self.hole_test_unwind = 0.0;
                self.hole_test_tau0 = self.pose.integral_torque();
                self.hole_test_centre_sum = [0.0, 0.0];
                self.hole_test_centre_phase = 0.0;
                self.hole_centre = None;
                self.hole_centre_t = 0.0;
                self.hole_tests_started = self.hole_tests_started.saturating_add(1);
                self.p_ref.y = p_ht.y;
                self.p_ref.z = p_ht.z;
                self.v_ref = Vec3::zeros();
                let mut i = self.pose.integral_force();
                i.y = self.free_flight_integral.y;
                i.z = self.free_flight_integral.z;
                self.pose.set_integral_force(i);
            }
            Screwing => {
                self.manip.start(servo);
                self.screw_x0 = p_ht.x;
            }
            Detaching => {
                self.manip.stop();
            }
        }
        self.hole_test_requested = false;
        self.state = to;
        self.t_state = 0.0;
    }
}
