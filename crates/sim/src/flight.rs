//! One simulated mission: the world (truth) stepped at `sim.dt`, the unchanged onboard software
//! stepped at its own rate on what the sensors deliver, and a typed outcome at the end.

use aeroscrew_onboard::autopilot::Telemetry;
use aeroscrew_onboard::calibration::Calibration;
use aeroscrew_onboard::control::allocation::ROTORS;
use aeroscrew_onboard::math::Vec3;
use aeroscrew_onboard::mission::fsm::MissionEnd;
use aeroscrew_onboard::{Autopilot, MissionState, ServoCommand};
use rand::Rng;
use serde::Serialize;

use crate::config::SimConfig;
use crate::rigid_body::RigidBody;
use crate::truth::ModelError;
use crate::wall::{ScrewPhase, Wall};
use crate::world::{STREAM_HOLE, World, rng_for};

/// How a flight ended (RotorPy's `ExitStatus`, for this mission).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Hash, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Screw completely in, vehicle back in free flight.
    Success,
    /// The mission gave up and came home safely (or came home without the screw in).
    Aborted,
    /// Attitude, impact, rotor strike, invalid command or fly-away.
    Crashed,
    /// The mission time limit passed.
    Timeout,
}

impl Outcome {
    /// Name as in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Success => "success",
            Self::Aborted => "aborted",
            Self::Crashed => "crashed",
            Self::Timeout => "timeout",
        }
    }

    /// All outcomes.
    pub const ALL: [Outcome; 4] = [Self::Success, Self::Aborted, Self::Crashed, Self::Timeout];
}

/// One state transition.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TransitionRecord {
    /// Time, s.
    pub t: f64,
    /// From state.
    pub from: &'static str,
    /// To state.
    pub to: &'static str,
    /// Why.
    pub reason: &'static str,
}

/// Truth at one logged instant.
#[derive(Clone, Copy, Debug, Default)]
pub struct TruthSample {
    /// p_WB, m.
    pub p_wb: Vec3,
    /// q_WB (w, x, y, z).
    pub q_wb: [f64; 4],
    /// TCP in plate coordinates (x out of the wall), m.
    pub p_tcp_plate: Vec3,
    /// Contact force on the vehicle at the TCP, W, N.
    pub contact_force_w: Vec3,
    /// Normal contact force, N.
    pub normal_force: f64,
    /// Screw load torque, N m.
    pub screw_torque: f64,
    /// Servo angle, rad.
    pub servo_angle: f64,
    /// Tip in the hole.
    pub in_hole: bool,
    /// Yaw of the body, rad.
    pub yaw: f64,
    /// Rotor speeds, rad/s.
    pub rotor_speeds: [f64; ROTORS],
}

/// One logged control period.
#[derive(Clone, Copy, Debug)]
pub struct LogSample {
    /// Mission state.
    pub state: MissionState,
    /// What the onboard software computed.
    pub onboard: Telemetry,
    /// What was true.
    pub truth: TruthSample,
}

/// Everything a flight records when asked.
#[derive(Clone, Debug, Default)]
pub struct FlightLog {
    /// Control-rate samples.
    pub samples: Vec<LogSample>,
    /// Origin of H in W, m.
    pub p_wh: [f64; 3],
    /// The desired search pattern in H (y, z), first passes, m.
    pub pattern: Vec<[f64; 2]>,
    /// True hole in H (y, z), m.
    pub hole_h: [f64; 2],
    /// Plate border in H: (y_min, y_max, z_min, z_max) where the tip centre stops, m.
    pub stops_h: [f64; 4],
    /// The onboard coverage map at the start of the flight (the prior on its grid).
    pub coverage_prior: Option<CoverageSnapshot>,
    /// The onboard coverage map as it stood on entering the last Hole Test (for a successful
    /// flight: when the hole was found), or at the end of a flight that never entered one.
    pub coverage_last: Option<CoverageSnapshot>,
}

/// A copy of the onboard coverage map (`mission::coverage`) at one moment, for Fig. 12. The map
/// is kept whatever the search: with the star or the spiral it shows what they covered.
#[derive(Clone, Debug, Default)]
pub struct CoverageSnapshot {
    /// Flight time, s.
    pub t: f64,
    /// Taken on entering Hole Test (not at the end of the flight).
    pub at_hole_test: bool,
    /// Lower corner of cell (0, 0) in H, m.
    pub origin: [f64; 2],
    /// Cell size, m.
    pub cell: f64,
    /// Cells in use along y and z.
    pub size: [usize; 2],
    /// Probability that the hole is in each cell and has not been passed, cell (i, j) at
    /// `j * size[0] + i`.
    pub mass: Vec<f32>,
}

impl CoverageSnapshot {
    /// The map `m` at time `t`.
    pub fn of(m: &aeroscrew_onboard::mission::CoverageMap, t: f64, at_hole_test: bool) -> Self {
        let size = m.size();
        let mut mass = Vec::with_capacity(size[0] * size[1]);
        for j in 0..size[1] {
            for i in 0..size[0] {
                mass.push(m.mass(i, j) as f32);
            }
        }
        Self {
            t,
            at_hole_test,
            origin: m.origin(),
            cell: m.cell(),
            size,
            mass,
        }
    }
}

/// Result of one flight.
#[derive(Clone, Debug, Serialize)]
pub struct FlightResult {
    /// Outcome.
    pub outcome: Outcome,
    /// Why it ended so (abort reason, crash cause), if not success.
    pub reason: Option<String>,
    /// Screw completely screwed in and left in the wall.
    pub screwed_in: bool,
    /// Vehicle in free flight at the end.
    pub free_flight_at_end: bool,
    /// From first entering Search Pattern to finally entering Hole Test, s (Fig. 11); 0 when the
    /// tip entered the hole at first contact; null if Hole Test was never entered.
    pub search_time_s: Option<f64>,
    /// Mission time, s.
    pub mission_time_s: f64,
    /// Hole tests started.
    pub hole_tests: u32,
    /// Hole tests failed.
    pub hole_tests_failed: u32,
    /// Failed hole tests started with the tip against a border (hard stop rejected).
    pub hard_stop_rejections: u32,
    /// Failed hole tests that started with the tip truly in the hole (wrong rejections).
    pub hole_tests_failed_in_hole: u32,
    /// Screwing started while the tip was not in the hole.
    pub false_screwing_starts: u32,
    /// Longest hole test, s.
    pub longest_hole_test_s: f64,
    /// Peak load torque on the screw, N m.
    pub peak_screw_torque_nm: f64,
    /// RMS of (true contact force - desired) while in Search Pattern, N: the desired is the
    /// onboard software's (`Telemetry::f_des`) where the judge is handed its telemetry
    /// (`Judge::on_control`), `mission.search_contact_force` where it is not (the px4 runtime's
    /// stand-in vehicles, whose onboard software runs in another process).
    pub contact_force_rms_error_n: Option<f64>,
    /// Largest |yaw error| in the 3 s after detaching, degrees.
    pub yaw_error_after_detach_deg: Option<f64>,
    /// RMS of |estimated - true external force| in free flight before the first contact, N (the
    /// onboard estimate of Eq. 9 against the true wind, drag and contact; model error shows here).
    pub wrench_error_free_flight_n: Option<f64>,
    /// RMS of (onboard contact-force estimate - true contact force) along the wall normal in
    /// Search Pattern, N (the estimate less the free-flight wrench learnt before contact).
    pub contact_force_estimate_error_n: Option<f64>,
    /// Contact detected with the tip not touching the wall (no true contact in the 0.5 s before).
    pub false_contact_detections: u32,
    /// Hole Test entered with the tip not truly in the hole (at a hard stop or on the plate).
    pub false_hole_detections: u32,
    /// Peak true normal force on the wall over the whole flight, N.
    pub peak_contact_force_n: f64,
    /// Peak true normal force from the start until the search (or the hole test) first begins:
    /// the first touch, N.
    pub first_touch_peak_force_n: f64,
    /// Time from the start to the first contact detection, s (null if never).
    pub approach_time_s: Option<f64>,
    /// Peak true lateral force at the tip (in the plate) while the tip is in the hole and the
    /// mission is Screwing, N (null if never screwing in the hole).
    pub peak_lateral_tip_force_n: Option<f64>,
    /// This flight's model error: the true vehicle against the onboard model.
    pub model_error: ModelError,
    /// This flight's plate-pose error: the true plate against the mission's belief
    /// (`wall.pose_error_*`; the hole moves with the plate).
    pub plate_error: crate::wall::PlateError,
    /// The world parameters this flight drew (`[randomize]`), by dotted name; empty without
    /// randomization.
    pub world: crate::randomize::WorldDraw,
    /// What the onboard calibration stage measured and the thresholds it chose, at the end of
    /// the flight (null where the onboard software's state is not known to the judge).
    pub calibration: Option<Calibration>,
    /// Seed.
    pub seed: u64,
    /// True hole minus expected (search centre), (y, z), m.
    pub hole_offset_m: [f64; 2],
    /// True hole from the plate centre, m.
    pub hole_m: [f64; 2],
    /// Expected hole from the plate centre, m.
    pub expected_m: [f64; 2],
    /// State transitions.
    pub transitions: Vec<TransitionRecord>,
    /// Recorded signals (only when asked for).
    #[serde(skip)]
    pub log: Option<FlightLog>,
}

/// What to fly.
#[derive(Clone, Debug)]
pub struct FlightSpec {
    /// Configuration.
    pub config: SimConfig,
    /// Seed of every random draw.
    pub seed: u64,
    /// True hole from the plate centre, (y, z) m; `None`: drawn from the seed within the pattern
    /// around the expected position.
    pub hole: Option<[f64; 2]>,
    /// TCP start in plate coordinates (y, z), m; `None`: in front of the expected hole.
    pub start: Option<[f64; 2]>,
    /// Record a log.
    pub record: bool,
}

/// Draw a point uniformly over a disc of radius `r`.
pub fn uniform_in_disc(rng: &mut impl Rng, r: f64) -> [f64; 2] {
    let rad = r * rng.random::<f64>().sqrt();
    let ang = std::f64::consts::TAU * rng.random::<f64>();
    [rad * ang.cos(), rad * ang.sin()]
}

/// The hole a seed draws for a configuration: from the true hole distribution
/// (`world.hole_dist`) or, without one, from the mission's hole prior (`search.prior`, default
/// uniform over the 6 cm pattern; the same stream and the same draws either way) around the
/// expected position, on the plate.
pub fn drawn_hole(config: &SimConfig, seed: u64) -> [f64; 2] {
    use aeroscrew_onboard::mission::PriorKind;
    let mut rng = rng_for(seed, STREAM_HOLE);
    let prior = config.world.hole_dist.unwrap_or(config.search.prior);
    let d = match prior.kind {
        PriorKind::Uniform => uniform_in_disc(&mut rng, prior.radius),
        PriorKind::Gaussian => {
            let y: f64 = rng.sample(rand_distr::StandardNormal);
            let z: f64 = rng.sample(rand_distr::StandardNormal);
            [prior.sigma * y, prior.sigma * z]
        }
    };
    let e = config.mission.expected_hole;
    let lim = config.wall.plate_half_size - config.wall.tip_radius;
    [
        (e[0] + d[0]).clamp(-lim, lim),
        (e[1] + d[1]).clamp(-lim, lim),
    ]
}

/// Fly one mission.
pub fn fly(spec: &FlightSpec) -> FlightResult {
    match Flight::new(spec) {
        Ok(mut f) => {
            while f.tick() {}
            f.result()
        }
        Err(refused) => *refused,
    }
}

/// One mission in progress: the loop of [`fly`] a physics step at a time, so that a caller can
/// act between control periods (the Python package's Gymnasium environment commands the search
/// velocity through `Autopilot::set_search_velocity`).
#[derive(Clone)]
pub struct Flight {
    cfg: SimConfig,
    drawn: crate::randomize::WorldDraw,
    seed: u64,
    autopilot: Autopilot,
    world: World,
    hole: [f64; 2],
    expected: [f64; 2],
    max_steps: u64,
    rotor_cmd: [f64; ROTORS],
    servo_cmd: ServoCommand,
    judge: Judge,
    log: Option<FlightLog>,
    end: Option<MissionEnd>,
    crash: Option<String>,
    t: f64,
    over: bool,
}

impl Flight {
    /// The world and the onboard software at the start of the mission, the world's randomized
    /// parameters drawn from the seed (`[randomize]`); a flight that cannot start (invalid
    /// onboard parameters, an invalid drawn world) is refused with its result.
    pub fn new(spec: &FlightSpec) -> Result<Self, Box<FlightResult>> {
        let (cfg, drawn) = match spec.config.randomize.draw(&spec.config, spec.seed) {
            Ok(d) => d,
            Err(e) => {
                // Campaigns and `fly` check every draw first; still a named outcome here.
                return Err(Box::new(FlightResult::refused(
                    spec,
                    format!("the drawn world cannot be flown: {e}"),
                )));
            }
        };
        let cfg = &cfg;
        let onboard_params = cfg.onboard_params();
        let autopilot = match Autopilot::new(onboard_params) {
            Ok(a) => a,
            Err(e) => {
                // Validated configs never get here; still a named outcome rather than a panic.
                return Err(Box::new(FlightResult::refused(
                    spec,
                    format!("invalid onboard parameters: {e}"),
                )));
            }
        };
        let hole = spec.hole.unwrap_or_else(|| drawn_hole(cfg, spec.seed));
        let expected = cfg.mission.expected_hole;
        let world = World::new(cfg, spec.seed, hole, spec.start.unwrap_or(expected));
        let p_wh = autopilot.p_wh();
        let max_steps = (cfg.sim.time_limit_s / world.dt).ceil() as u64;
        let rotor_cmd = world.rotors.speeds;
        let log = spec.record.then(|| FlightLog {
            p_wh: [p_wh.x, p_wh.y, p_wh.z],
            pattern: (0..4000)
                .map(|k| autopilot.pattern().at(k as f64 * 1e-3).p)
                .collect(),
            hole_h: [hole[0] - expected[0], hole[1] - expected[1]],
            stops_h: {
                let lim = cfg.wall.plate_half_size - cfg.wall.tip_radius;
                [
                    -lim - expected[0],
                    lim - expected[0],
                    -lim - expected[1],
                    lim - expected[1],
                ]
            },
            coverage_prior: Some(CoverageSnapshot::of(autopilot.coverage().map(), 0.0, false)),
            ..FlightLog::default()
        });
        Ok(Self {
            cfg: cfg.clone(),
            drawn,
            seed: spec.seed,
            autopilot,
            world,
            hole,
            expected,
            max_steps,
            rotor_cmd,
            servo_cmd: ServoCommand::default(),
            judge: Judge::new(),
            log,
            end: None,
            crash: None,
            t: 0.0,
            over: false,
        })
    }

    /// One physics step, preceded by a control period of the onboard software when one is due
    /// ([`Flight::control_due`]); false once the flight is over (then it does nothing).
    pub fn tick(&mut self) -> bool {
        if self.over || self.world.step >= self.max_steps {
            self.over = true;
            return false;
        }
        let cfg = &self.cfg;
        let world = &mut self.world;
        let judge = &mut self.judge;
        self.t = world.t();
        let t = self.t;
        if let Some(inputs) = world.sense() {
            let out = self.autopilot.step(&inputs);
            self.rotor_cmd = out.rotor_speeds;
            self.servo_cmd = out.servo;
            if let Some(tr) = out.transition {
                judge.on_transition(tr.from, tr.to, tr.reason.as_str(), t, world, cfg);
                if tr.to == MissionState::HoleTest
                    && let Some(l) = self.log.as_mut()
                {
                    l.coverage_last = Some(CoverageSnapshot::of(
                        self.autopilot.coverage().map(),
                        t,
                        true,
                    ));
                }
            }
            judge.on_control(out.state, self.autopilot.telemetry(), world);
            if let Some(l) = self.log.as_mut() {
                l.samples.push(LogSample {
                    state: judge.state,
                    onboard: *self.autopilot.telemetry(),
                    truth: truth_sample(world),
                });
            }
            if !world.commands_valid(&self.rotor_cmd) {
                self.crash = Some("rotor command NaN or out of range".into());
                self.over = true;
                return false;
            }
            if out.end.is_some() {
                self.end = out.end;
                self.over = true;
                return false;
            }
        }
        let contact = world.physics(&self.rotor_cmd, &self.servo_cmd);
        judge.on_physics_step(t, &contact, world, cfg);
        if let Some(c) = world.crash(cfg) {
            self.crash = Some(c);
            self.over = true;
            return false;
        }
        true
    }

    /// Whether the next [`Flight::tick`] starts with a control period of the onboard software.
    pub fn control_due(&self) -> bool {
        self.world.control_due()
    }

    /// Whether the flight is over.
    pub fn is_over(&self) -> bool {
        self.over
    }

    /// Why the flight crashed, if it did (the crash rules' verdict, as in the result's reason).
    pub fn crash(&self) -> Option<&str> {
        self.crash.as_deref()
    }

    /// Mission state after the last control period.
    pub fn state(&self) -> MissionState {
        self.judge.state
    }

    /// The onboard software.
    pub fn autopilot(&self) -> &Autopilot {
        &self.autopilot
    }

    /// The onboard software, to command it from outside (e.g. its external search velocity).
    pub fn autopilot_mut(&mut self) -> &mut Autopilot {
        &mut self.autopilot
    }

    /// The truth.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Time of the last step, s.
    pub fn t(&self) -> f64 {
        self.t
    }

    /// State transitions so far.
    pub fn transitions(&self) -> &[TransitionRecord] {
        &self.judge.stats.transitions
    }

    /// The result (the flight as it stands if it is not over).
    pub fn result(self) -> FlightResult {
        let Flight {
            cfg,
            drawn,
            seed,
            world,
            hole,
            expected,
            judge,
            mut log,
            end,
            crash,
            t,
            autopilot,
            ..
        } = self;
        if let Some(l) = log.as_mut()
            && l.coverage_last.is_none()
        {
            l.coverage_last = Some(CoverageSnapshot::of(autopilot.coverage().map(), t, false));
        }
        let mut r = judge.result(&world, &cfg, t, end, crash);
        r.calibration = Some(*autopilot.calibration());
        r.seed = seed;
        r.world = drawn;
        r.hole_offset_m = [hole[0] - expected[0], hole[1] - expected[1]];
        r.hole_m = hole;
        r.expected_m = expected;
        r.log = log;
        r
    }

    /// The world parameters this flight drew (`[randomize]`), by dotted name.
    pub fn drawn_world(&self) -> &crate::randomize::WorldDraw {
        &self.drawn
    }

    /// The configuration this flight flies: the scenario with its drawn world.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
}

/// Judges one flight from the simulator's truth: the outcome, the crash rules' verdict as given,
/// and every statistic of [`FlightResult`]. [`fly`] uses it; so does a stand-in vehicle stepping a
/// [`World`] from outside, fed the transitions the onboard software reports over its link.
///
/// The estimate-error statistics (`wrench_error_free_flight_n`, `contact_force_estimate_error_n`)
/// need the onboard telemetry each control period ([`Judge::on_control`]); a caller that has no
/// such telemetry gets them as `None`.
#[derive(Clone)]
pub struct Judge {
    stats: Stats,
    last_contact_t: f64,
    /// Mission state as last reported by the onboard software.
    pub state: MissionState,
}

impl Default for Judge {
    fn default() -> Self {
        Self::new()
    }
}

impl Judge {
    /// A judge at the start of a flight.
    pub fn new() -> Self {
        Self {
            stats: Stats::default(),
            last_contact_t: f64::NEG_INFINITY,
            state: MissionState::TrajectoryTracking,
        }
    }

    /// A state transition the onboard software took at time `t` (`reason` as
    /// [`Reason::as_str`](aeroscrew_onboard::mission::fsm::Reason::as_str) names it), judged
    /// against the truth now.
    pub fn on_transition(
        &mut self,
        from: MissionState,
        to: MissionState,
        reason: &'static str,
        t: f64,
        world: &World,
        cfg: &SimConfig,
    ) {
        if to == MissionState::Contact
            && reason == aeroscrew_onboard::mission::fsm::Reason::ContactDetected.as_str()
            && t - self.last_contact_t > 0.5
        {
            self.stats.false_contact_detections += 1;
        }
        self.stats.on_transition(
            from,
            to,
            reason,
            t,
            &world.wall,
            &world.body,
            world.p_bt,
            cfg,
        );
        self.state = to;
    }

    /// Once per control period, after any transition: the mission state and the onboard
    /// estimates, judged against the truth.
    pub fn on_control(&mut self, state: MissionState, tm: &Telemetry, world: &World) {
        self.state = state;
        self.stats.on_control(state, tm, world);
    }

    /// After each physics step at time `t` (the step's start), with its contact forces.
    pub fn on_physics_step(
        &mut self,
        t: f64,
        contact: &crate::wall::ContactForces,
        world: &World,
        cfg: &SimConfig,
    ) {
        let stats = &mut self.stats;
        if contact.normal > 0.0 {
            self.last_contact_t = t;
        }
        stats.on_step(
            self.state,
            contact,
            &world.wall,
            cfg.mission.search_contact_force,
        );
        if let Some(td) = stats.detach_t
            && t - td <= 3.0
        {
            stats.yaw_after_detach = stats.yaw_after_detach.max(yaw_of(&world.body).abs());
        }
    }

    /// The result at time `t`, given how the mission ended (`None`: it did not) and the crash
    /// verdict if any. The caller fills in seed, hole, expected and log.
    pub fn result(
        self,
        world: &World,
        cfg: &SimConfig,
        t: f64,
        end: Option<MissionEnd>,
        crash: Option<String>,
    ) -> FlightResult {
        let stats = self.stats;
        let wall = &world.wall;
        let screwed_in = wall.screwed_in();
        let tcp_clear = wall.to_plate(&world.p_wt()).x > 0.05;
        let free_flight_at_end = crash.is_none() && tcp_clear && t - self.last_contact_t > 0.5;
        let (outcome, reason) = if let Some(c) = crash {
            (Outcome::Crashed, Some(c))
        } else {
            match end {
                Some(MissionEnd::Completed) if screwed_in && free_flight_at_end => {
                    (Outcome::Success, None)
                }
                Some(MissionEnd::Completed) => (
                    Outcome::Aborted,
                    Some("mission ended believing the screw tightened, but it is not in".into()),
                ),
                Some(MissionEnd::Aborted(r)) => (Outcome::Aborted, Some(r.as_str().into())),
                None => (
                    Outcome::Timeout,
                    Some(format!("mission time limit {} s", cfg.sim.time_limit_s)),
                ),
            }
        };
        FlightResult {
            outcome,
            reason,
            screwed_in,
            free_flight_at_end,
            search_time_s: stats.search_time(),
            mission_time_s: t,
            hole_tests: stats.hole_tests,
            hole_tests_failed: stats.hole_tests_failed,
            hard_stop_rejections: stats.hard_stop_rejections,
            hole_tests_failed_in_hole: stats.failed_in_hole,
            false_screwing_starts: stats.false_screwing_starts,
            longest_hole_test_s: stats.longest_hole_test,
            peak_screw_torque_nm: wall.peak_torque,
            contact_force_rms_error_n: (stats.search_samples > 0)
                .then(|| (stats.force_err_sq / stats.search_samples as f64).sqrt()),
            yaw_error_after_detach_deg: stats.detach_t.map(|_| stats.yaw_after_detach.to_degrees()),
            wrench_error_free_flight_n: (stats.free_samples > 0)
                .then(|| (stats.free_err_sq / stats.free_samples as f64).sqrt()),
            contact_force_estimate_error_n: (stats.search_est_samples > 0)
                .then(|| (stats.contact_est_err_sq / stats.search_est_samples as f64).sqrt()),
            false_contact_detections: stats.false_contact_detections,
            false_hole_detections: stats.false_hole_detections,
            peak_contact_force_n: stats.peak_normal,
            first_touch_peak_force_n: stats.first_touch_peak,
            approach_time_s: stats.approach_t,
            peak_lateral_tip_force_n: stats.peak_lateral_screwing,
            model_error: world.model_error,
            plate_error: world.plate_error,
            world: Default::default(),
            calibration: None,
            seed: 0,
            hole_offset_m: [0.0, 0.0],
            hole_m: [0.0, 0.0],
            expected_m: cfg.mission.expected_hole,
            transitions: stats.transitions,
            log: None,
        }
    }
}

impl FlightResult {
    fn refused(spec: &FlightSpec, reason: String) -> Self {
        FlightResult {
            outcome: Outcome::Aborted,
            reason: Some(reason),
            screwed_in: false,
            free_flight_at_end: false,
            search_time_s: None,
            mission_time_s: 0.0,
            hole_tests: 0,
            hole_tests_failed: 0,
            hard_stop_rejections: 0,
            hole_tests_failed_in_hole: 0,
            false_screwing_starts: 0,
            longest_hole_test_s: 0.0,
            peak_screw_torque_nm: 0.0,
            contact_force_rms_error_n: None,
            yaw_error_after_detach_deg: None,
            wrench_error_free_flight_n: None,
            contact_force_estimate_error_n: None,
            false_contact_detections: 0,
            false_hole_detections: 0,
            peak_contact_force_n: 0.0,
            first_touch_peak_force_n: 0.0,
            approach_time_s: None,
            peak_lateral_tip_force_n: None,
            model_error: ModelError::default(),
            plate_error: Default::default(),
            world: Default::default(),
            calibration: None,
            seed: spec.seed,
            hole_offset_m: [0.0, 0.0],
            hole_m: [0.0, 0.0],
            expected_m: spec.config.mission.expected_hole,
            transitions: Vec::new(),
            log: None,
        }
    }
}

fn yaw_of(body: &RigidBody) -> f64 {
    let r = body.rotation();
    r[(1, 0)].atan2(r[(0, 0)])
}

fn truth_sample(w: &World) -> TruthSample {
    let body = &w.body;
    let c = &w.contact;
    TruthSample {
        p_wb: w.p_wb(),
        q_wb: [body.q.w, body.q.i, body.q.j, body.q.k],
        p_tcp_plate: w.wall.to_plate(&w.p_wt()),
        contact_force_w: c.force_w,
        normal_force: c.normal,
        screw_torque: c.shaft_torque,
        servo_angle: w.servo.theta,
        in_hole: w.wall.in_hole || w.wall.phase == ScrewPhase::Threaded,
        yaw: yaw_of(body),
        rotor_speeds: w.rotors.speeds,
    }
}

#[derive(Clone, Default)]
struct Stats {
    transitions: Vec<TransitionRecord>,
    first_search_t: Option<f64>,
    last_hole_test_t: Option<f64>,
    direct_hit: bool,
    hole_tests: u32,
    hole_tests_failed: u32,
    hard_stop_rejections: u32,
    failed_in_hole: u32,
    hole_test_at_stop: bool,
    hole_test_in_hole: bool,
    hole_test_start: f64,
    longest_hole_test: f64,
    false_screwing_starts: u32,
    force_err_sq: f64,
    search_samples: u64,
    /// The contact force the onboard software tracks, from its telemetry (`Telemetry::f_des`):
    /// the search pushes with `contact_force` until its depth veto is armed.
    f_des: Option<f64>,
    detach_t: Option<f64>,
    yaw_after_detach: f64,
    free_err_sq: f64,
    free_samples: u64,
    contact_est_err_sq: f64,
    search_est_samples: u64,
    false_contact_detections: u32,
    false_hole_detections: u32,
    peak_normal: f64,
    first_touch_peak: f64,
    first_touch_over: bool,
    approach_t: Option<f64>,
    peak_lateral_screwing: Option<f64>,
}

impl Stats {
    #[allow(clippy::too_many_arguments)]
    fn on_transition(
        &mut self,
        from: MissionState,
        to: MissionState,
        reason: &'static str,
        t: f64,
        wall: &Wall,
        body: &RigidBody,
        p_bt: Vec3,
        cfg: &SimConfig,
    ) {
        use MissionState::*;
        self.transitions.push(TransitionRecord {
            t,
            from: from.as_str(),
            to: to.as_str(),
            reason,
        });
        if to == SearchPattern && self.first_search_t.is_none() {
            self.first_search_t = Some(t);
        }
        if to == Contact && self.approach_t.is_none() {
            self.approach_t = Some(t);
        }
        if matches!(to, SearchPattern | HoleTest) {
            self.first_touch_over = true;
        }
        if to == HoleTest && !(wall.in_hole || wall.phase == ScrewPhase::Threaded) {
            self.false_hole_detections += 1;
        }
        if to == HoleTest {
            self.hole_tests += 1;
            self.last_hole_test_t = Some(t);
            if self.first_search_t.is_none() {
                self.direct_hit = true;
            }
            self.hole_test_start = t;
            let p = wall.to_plate(&(body.p + body.rotation() * p_bt));
            let lim = cfg.wall.plate_half_size - cfg.wall.tip_radius - 5e-4;
            self.hole_test_at_stop = p.y.abs() >= lim || p.z.abs() >= lim;
            // Judged where the test starts: a tip pushed out of the hole by the test itself
            // was still wrongly rejected.
            self.hole_test_in_hole = wall.in_hole || wall.phase == ScrewPhase::Threaded;
        }
        if from == HoleTest {
            self.longest_hole_test = self.longest_hole_test.max(t - self.hole_test_start);
            if to != Screwing {
                self.hole_tests_failed += 1;
                if self.hole_test_at_stop {
                    self.hard_stop_rejections += 1;
                }
                if self.hole_test_in_hole {
                    self.failed_in_hole += 1;
                }
            }
        }
        if to == Screwing && !(wall.in_hole || wall.phase == ScrewPhase::Threaded) {
            self.false_screwing_starts += 1;
        }
        if from == Detaching && to == TrajectoryTracking {
            self.detach_t = Some(t);
            self.yaw_after_detach = 0.0;
        }
    }

    /// Once per control period: the onboard estimates against the truth.
    fn on_control(&mut self, state: MissionState, tm: &Telemetry, world: &World) {
        self.f_des = tm.f_des;
        if state == MissionState::TrajectoryTracking && self.approach_t.is_none() {
            let e = tm.f_ext_w - world.external_force_w();
            self.free_err_sq += e.norm_squared();
            self.free_samples += 1;
        }
        if state == MissionState::SearchPattern {
            let e = tm.f_contact_w.x - world.contact.force_w.x;
            self.contact_est_err_sq += e * e;
            self.search_est_samples += 1;
        }
    }

    fn on_step(
        &mut self,
        state: MissionState,
        c: &crate::wall::ContactForces,
        wall: &Wall,
        f_des: f64,
    ) {
        self.peak_normal = self.peak_normal.max(c.normal);
        if !self.first_touch_over {
            self.first_touch_peak = self.first_touch_peak.max(c.normal);
        }
        if state == MissionState::Screwing && (wall.in_hole || wall.phase == ScrewPhase::Threaded) {
            let f = wall.to_plate_dir(&c.force_w);
            let lat = f.y.hypot(f.z);
            self.peak_lateral_screwing = Some(self.peak_lateral_screwing.unwrap_or(0.0).max(lat));
        }
        if state == MissionState::SearchPattern {
            let e = c.normal - self.f_des.unwrap_or(f_des);
            self.force_err_sq += e * e;
            self.search_samples += 1;
        }
    }

    fn search_time(&self) -> Option<f64> {
        match (self.first_search_t, self.last_hole_test_t) {
            (Some(s), Some(h)) if h >= s => Some(h - s),
            (None, Some(_)) if self.direct_hit => Some(0.0),
            // The only hole tests came at first contact, before the search, and the search never
            // found the hole afterwards: Hole Test was never entered from the search.
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hole search time: from first entering Search Pattern to finally entering Hole Test; 0 for
    /// a tip in the hole at first contact; none when Hole Test was entered only at first contact
    /// (and failed) and never again from the search (it used to read 0.0).
    #[test]
    fn search_time_is_none_when_only_a_first_contact_hole_test_failed() {
        let s = |first, last, direct| Stats {
            first_search_t: first,
            last_hole_test_t: last,
            direct_hit: direct,
            ..Stats::default()
        };
        assert_eq!(s(Some(5.0), Some(30.0), false).search_time(), Some(25.0));
        assert_eq!(s(None, Some(4.0), true).search_time(), Some(0.0));
        assert_eq!(s(Some(6.0), Some(4.0), true).search_time(), None);
        assert_eq!(s(Some(6.0), None, false).search_time(), None);
    }
}
