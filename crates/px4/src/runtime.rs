//! `aeroscrew px4`: the unchanged onboard [`Autopilot`] on PX4's ROS 2 interface.
//!
//! One control period per `sensor_combined` sample, as PX4's own controllers run on it: the IMU
//! sample's time stamp is the onboard clock, the newest motion-capture pose and servo reading go
//! in with it, and the rotor commands go out as `actuator_motors` (with `offboard_control_mode`,
//! `direct_actuator = true`, in the same period). A watchdog on the monotonic clock bounds the
//! wait for the next sample.
//!
//! Sequence: wait for IMU and motion capture (nothing is published before both arrive; the IMU
//! rate must match `onboard.rate_hz`); stream the offboard heartbeat (`offboard_control_mode`
//! only: `actuator_motors` would reach the mixer beside PX4's own control allocator, which
//! publishes the same uORB topic in every other mode) while the pilot arms and switches to
//! offboard (this runtime never arms nor switches modes); step the mission and publish
//! `actuator_motors` once PX4 reports armed and offboard (`vehicle_control_mode`: armed, offboard,
//! allocator off; or `vehicle_status_v1`, whichever is newer); after the mission has ended, keep
//! flying the onboard's hold at home until the pilot leaves offboard.
//!
//! Safety ([`Stop`] names how a run ends):
//! - IMU silent beyond `imu_timeout`: no control is possible; servo torque off, streaming stops,
//!   so PX4's offboard-loss failsafe takes over.
//! - motion capture silent beyond `mocap_timeout`: the mission is aborted (servo torque off; the
//!   onboard software dead-reckons and, after its own `mission.mocap_timeout_s`, flies home);
//!   beyond `estimate_timeout` the estimate cannot recover: streaming stops.
//! - a non-finite or out-of-range rotor command is never published; five in a row stop streaming.
//! - the pilot leaving offboard (or disarming) stops the mission and the servo.
//! - SIGINT/SIGTERM: servo torque off, streaming stops, then the process exits.
//! - a malformed or non-finite message is counted and ignored.

use crate::dds::{Dds, DdsError, qos_best_effort, qos_reliable, spawn_reader};
use crate::dynamixel::{Screwdriver, ServoError};
use crate::frames::{self, MocapFrame};
use crate::motors;
use crate::msgs::{
    self, ActuatorMotors, MissionEvent, MissionStatus, OffboardControlMode, PoseStamped,
    SensorCombined, VehicleControlMode, VehicleOdometry, VehicleStatus, topics,
};
use aeroscrew_onboard::mission::fsm::MissionEnd;
use aeroscrew_onboard::{
    Autopilot, ImuSample, Inputs, MocapSample, OnboardParams, ServoCommand, ServoFeedback,
};
use ros2_client::Publisher;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Where the motion capture goes for PX4's own estimator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Px4Odometry {
    /// `/fmu/in/vehicle_visual_odometry`: what EKF2 (PX4's default estimator) fuses, with
    /// `EKF2_EV_CTRL`.
    #[default]
    Visual,
    /// `/fmu/in/vehicle_mocap_odometry`: read by LPE and attitude_estimator_q, not by EKF2.
    Mocap,
    /// Not sent (PX4 estimates from its own sensors).
    Off,
}

/// Runtime settings.
#[derive(Clone, Debug)]
pub struct RuntimeConfig {
    /// DDS domain (PX4's `UXRCE_DDS_DOM_ID`). Default 0.
    pub domain_id: u16,
    /// Motion-capture topic (`geometry_msgs/msg/PoseStamped`).
    pub mocap_topic: String,
    /// Where the motion-capture frame lies in W.
    pub mocap_frame: MocapFrame,
    /// Capture-to-arrival delay of a pose, s: the pose is fused as captured this long before it
    /// arrived, on the IMU clock. Default 0.01 s (the simulator's; measure your system's).
    pub mocap_latency: f64,
    /// Servo port (U2D2), or `None` to fly without the screwdriver.
    pub servo: Option<PathBuf>,
    /// Servo ID. Default 1.
    pub servo_id: u8,
    /// Servo baud rate. Default 1 Mbit/s.
    pub servo_baud: u32,
    /// Onboard parameters (as `fly --config`).
    pub params: OnboardParams,
    /// MCAP log of the mission status, events and commands.
    pub log: Option<PathBuf>,
    /// Longest IMU silence, s. Default (`None`): five periods of the rate the IMU arrives at
    /// (20 ms at 250 Hz, 50 ms at PX4 v1.17's stock 100 Hz).
    pub imu_timeout: Option<f64>,
    /// Longest motion-capture silence before the mission is aborted, s. Default 0.5.
    pub mocap_timeout: f64,
    /// Longest motion-capture silence before streaming stops, s. Default 1.5.
    pub estimate_timeout: f64,
    /// Give up waiting for IMU and motion capture after this long, s (`None`: wait forever).
    pub wait_timeout: Option<f64>,
    /// The topic the poses go to for PX4's estimator. Default EKF2's external vision.
    pub px4_odometry: Px4Odometry,
}

impl RuntimeConfig {
    /// Settings with the defaults above.
    pub fn new(params: OnboardParams) -> Self {
        Self {
            domain_id: 0,
            mocap_topic: topics::DEFAULT_MOCAP.into(),
            mocap_frame: MocapFrame::default(),
            mocap_latency: 0.01,
            servo: None,
            servo_id: 1,
            servo_baud: 1_000_000,
            params,
            log: None,
            imu_timeout: None,
            mocap_timeout: 0.5,
            estimate_timeout: 1.5,
            wait_timeout: None,
            px4_odometry: Px4Odometry::Visual,
        }
    }

    /// Check the settings against each other; the message says which contradict.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if let Some(t) = self.imu_timeout {
            if !pos(t) {
                return Err("--imu-timeout must be a positive number of seconds".into());
            }
            check_imu_timeout(t, self.params.rate_hz.0)?;
        }
        if !pos(self.mocap_timeout) || !pos(self.estimate_timeout) {
            return Err("--mocap-timeout and --estimate-timeout must be positive".into());
        }
        if self.estimate_timeout < self.mocap_timeout {
            return Err(format!(
                "--estimate-timeout {} s is shorter than --mocap-timeout {} s: streaming would stop before the mission is aborted",
                self.estimate_timeout, self.mocap_timeout
            ));
        }
        if !(self.mocap_latency.is_finite() && (0.0..0.5).contains(&self.mocap_latency)) {
            return Err("--mocap-latency must be in [0, 0.5) s".into());
        }
        if !self.mocap_frame.yaw.is_finite()
            || !self.mocap_frame.origin_w.iter().all(|x| x.is_finite())
        {
            return Err("the motion-capture frame must be finite".into());
        }
        if self.servo_id > 252 {
            return Err(format!(
                "--servo-id {} is not a Dynamixel ID (0-252)",
                self.servo_id
            ));
        }
        crate::dds::ros_name(&self.mocap_topic).map_err(|e| e.0)?;
        Ok(())
    }
}

/// The IMU rates the onboard software flies at on PX4's wire, Hz: `sensor_combined` arriving
/// at a rate in this range (by its time stamps) is flown at that rate; outside it the runtime
/// refuses to start. The range is what was measured to fly the mission in simulation
/// (`campaign` at `onboard.rate_hz` 100 with PX4's DDS delivery, and 250; README, "Fly with
/// stock PX4").
pub const IMU_RATES_HZ: (f64, f64) = (90.0, 260.0);

/// IMU intervals the rate is measured over before anything is streamed (1 s at 100 Hz).
pub const RATE_SAMPLES: usize = 100;

/// An explicit `--imu-timeout` must allow 1.5 control periods at `rate_hz`.
fn check_imu_timeout(t: f64, rate_hz: f64) -> Result<(), String> {
    if t < 1.5 / rate_hz {
        return Err(format!(
            "--imu-timeout {t} s is shorter than 1.5 control periods ({:.4} s at {rate_hz} Hz): every sample would look late",
            1.5 / rate_hz
        ));
    }
    Ok(())
}

/// The control rate for `sensor_combined` arriving at `measured` Hz (by its time stamps: the
/// mean of the middle 80 % of the first intervals)
/// with `onboard.rate_hz` = `configured`: the configured rate when they agree within 10 %,
/// else the measured rate rounded to a whole Hz when it is in [`IMU_RATES_HZ`], else the reason
/// to refuse.
pub fn control_rate(measured: f64, configured: f64) -> Result<f64, String> {
    if (measured - configured).abs() <= 0.1 * configured {
        return Ok(configured);
    }
    let (lo, hi) = IMU_RATES_HZ;
    if measured.is_finite() && (lo..=hi).contains(&measured) {
        return Ok(measured.round());
    }
    Err(format!(
        "sensor_combined arrives at {measured:.0} Hz (by its time stamps) but onboard.rate_hz is {configured} Hz, and the onboard software flies at {lo:.0}-{hi:.0} Hz: stock PX4 v1.17 forwards sensor_combined over DDS at 100 Hz (uxrce_dds_client's 10 ms poll); check IMU_INTEG_RATE (250), or build PX4 with `rate_limit: 250.` on /fmu/out/sensor_combined in src/modules/uxrce_dds_client/dds_topics.yaml (the sc250 patch) for 250 Hz"
    ))
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Stop {
    /// The mission ended (completed or aborted) and the pilot then left offboard.
    MissionEnded(MissionEnd),
    /// Settings contradict the vehicle or the link (exit code 2).
    Refused(String),
    /// IMU silent too long: streaming stopped.
    ImuStale(f64),
    /// Motion capture silent too long: streaming stopped.
    EstimateLost(f64),
    /// Rotor commands invalid five periods in a row: streaming stopped.
    InvalidCommands(String),
    /// The pilot left offboard (or disarmed) before the mission ended.
    LeftOffboard,
    /// Nothing to fly with: IMU or motion capture never arrived in the wait limit.
    NoInputs(String),
    /// SIGINT (2) or SIGTERM (15).
    Signal(i32),
    /// The servo link failed during the mission.
    ServoFailed(String),
}

impl Stop {
    /// Process exit code: 0 completed, 1 the mission aborted itself, 2 refused settings, 3 a
    /// runtime failsafe (stale input, invalid commands, servo link), 4 the pilot left offboard,
    /// 128 + signal.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::MissionEnded(MissionEnd::Completed) => 0,
            Self::MissionEnded(MissionEnd::Aborted(_)) => 1,
            Self::Refused(_) => 2,
            Self::ImuStale(_)
            | Self::EstimateLost(_)
            | Self::InvalidCommands(_)
            | Self::NoInputs(_)
            | Self::ServoFailed(_) => 3,
            Self::LeftOffboard => 4,
            Self::Signal(s) => 128 + *s as u8,
        }
    }

    /// One line for the operator.
    pub fn message(&self) -> String {
        match self {
            Self::MissionEnded(MissionEnd::Completed) => "mission completed".into(),
            Self::MissionEnded(MissionEnd::Aborted(r)) => {
                format!("mission aborted ({})", r.as_str())
            }
            Self::Refused(m) => format!("refused: {m}"),
            Self::ImuStale(s) => format!(
                "IMU silent for {:.0} ms: mission aborted, servo torque off, offboard setpoints stopped (PX4's offboard-loss failsafe takes over)",
                s * 1e3
            ),
            Self::EstimateLost(s) => format!(
                "no motion capture for {s:.2} s, the estimate cannot recover: servo torque off, offboard setpoints stopped (PX4's offboard-loss failsafe takes over)"
            ),
            Self::InvalidCommands(m) => format!(
                "rotor commands invalid five periods in a row ({m}): none published, offboard setpoints stopped"
            ),
            Self::LeftOffboard => {
                "the pilot left offboard mode: mission stopped, servo torque off, streaming stopped"
                    .into()
            }
            Self::NoInputs(m) => format!("{m}: nothing was streamed"),
            Self::Signal(s) => format!("signal {s}: servo torque off, offboard setpoints stopped"),
            Self::ServoFailed(m) => {
                format!("servo link failed ({m}): mission aborted, offboard setpoints stopped")
            }
        }
    }
}

/// Counters of a run, printed at the end.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RunStats {
    /// Control periods stepped.
    pub periods: u64,
    /// `actuator_motors` published.
    pub commands_published: u64,
    /// Commands withheld because non-finite or out of range.
    pub commands_refused: u64,
    /// IMU samples refused (non-finite, invalid or repeated time stamp, undecodable).
    pub imu_refused: u64,
    /// Poses refused (non-finite, not a rotation, undecodable).
    pub mocap_refused: u64,
    /// Status messages that could not be decoded.
    pub status_refused: u64,
    /// Mission state transitions.
    pub transitions: u64,
    /// The runtime's own share of the sensor-in to actuator-out latency: from an IMU sample's
    /// arrival (its reader thread) to its `actuator_motors` handed to DDS, median, us.
    pub latency_p50_us: f64,
    /// The same, 99th percentile, us.
    pub latency_p99_us: f64,
    /// The same, largest, us.
    pub latency_max_us: f64,
    /// Longest wall-clock interval between two IMU samples' arrivals once streaming, ms: what
    /// the IMU watchdog (`--imu-timeout`) must allow on this machine.
    pub imu_silence_max_ms: f64,
    /// What the onboard calibration stage measured and the thresholds it chose, at the stop
    /// (`aeroscrew_onboard::calibration`).
    pub calibration: Option<aeroscrew_onboard::calibration::Calibration>,
}

/// A fixed histogram of latencies (10 us bins up to 100 ms, the rest in the last bin): memory
/// does not grow with the length of a flight.
struct LatencyHistogram {
    bins: Box<[u32; Self::BINS]>,
    count: u64,
    max_us: f64,
}

impl LatencyHistogram {
    const BINS: usize = 10_000;
    const BIN_US: f64 = 10.0;

    fn new() -> Self {
        Self {
            bins: Box::new([0; Self::BINS]),
            count: 0,
            max_us: 0.0,
        }
    }

    fn add(&mut self, d: Duration) {
        let us = d.as_secs_f64() * 1e6;
        let i = ((us / Self::BIN_US) as usize).min(Self::BINS - 1);
        self.bins[i] = self.bins[i].saturating_add(1);
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    /// The upper edge of the bin holding quantile `q` (0 when empty), us.
    fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((self.count as f64 * q).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= rank {
                // The last bin holds everything beyond it: its largest is the largest seen.
                if i == Self::BINS - 1 {
                    return self.max_us;
                }
                return ((i + 1) as f64 * Self::BIN_US).min(self.max_us);
            }
        }
        self.max_us
    }
}

// Each sample keeps its arrival instant; status messages do not need theirs.
#[allow(dead_code)]
enum Event {
    Imu(Result<SensorCombined, String>, Instant),
    Mocap(Result<PoseStamped, String>, Instant),
    Status(Result<VehicleStatus, String>, Instant),
    ControlMode(Result<VehicleControlMode, String>, Instant),
}

/// Failed servo transfers in a row that, once [`SERVO_SILENT_S`] has also passed without a good
/// one, stop the mission ([`Stop::ServoFailed`]). A lost or late status packet (dynamixel2 waits
/// 34 ms beyond the transfer time) is retried: RS-485 links drop one now and then, and so does
/// the pseudo-terminal emulator on a loaded machine (seen: three timeouts in a row at a load
/// average of 7).
pub const SERVO_FAILURES_IN_A_ROW: u32 = 3;
/// Longest time without a good servo transfer before the link counts as failed, s.
pub const SERVO_SILENT_S: f64 = 0.5;

/// The servo on a thread of its own, so that the serial link's round trips never delay the
/// control period: each period posts the command and reads the newest feedback.
struct ServoLink {
    cmd: Arc<Mutex<(ServoCommand, u64)>>,
    fb: Arc<Mutex<Result<ServoFeedback, String>>>,
    stop: Arc<AtomicBool>,
    wake: std::sync::mpsc::Sender<()>,
    thread: Option<std::thread::JoinHandle<Result<(), String>>>,
}

impl ServoLink {
    fn start(mut s: Screwdriver) -> Self {
        let cmd = Arc::new(Mutex::new((ServoCommand::default(), 0u64)));
        let fb = Arc::new(Mutex::new(Ok(ServoFeedback::default())));
        let stop = Arc::new(AtomicBool::new(false));
        let (wake, woken) = mpsc::channel::<()>();
        let (c2, f2, s2) = (cmd.clone(), fb.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("servo".into())
            .spawn(move || {
                let mut run = || -> Result<(), ServoError> {
                    let mut failures = 0;
                    let mut last_ok = Instant::now();
                    while !s2.load(Ordering::Relaxed) {
                        let _ = woken.recv_timeout(Duration::from_millis(20));
                        if s2.load(Ordering::Relaxed) {
                            break;
                        }
                        let c = c2.lock().map(|g| g.0).unwrap_or_default();
                        match s.command(&c).and_then(|()| s.read()) {
                            Ok(r) => {
                                failures = 0;
                                last_ok = Instant::now();
                                if let Ok(mut g) = f2.lock() {
                                    *g = Ok(r);
                                }
                            }
                            // A lost or late status packet is retried in the next round; the
                            // control period keeps the newest good feedback meanwhile.
                            Err(e) => {
                                failures += 1;
                                if failures >= SERVO_FAILURES_IN_A_ROW
                                    && last_ok.elapsed().as_secs_f64() > SERVO_SILENT_S
                                {
                                    return Err(e);
                                }
                            }
                        }
                    }
                    Ok(())
                };
                let r = run().map_err(|e| e.to_string());
                if let Err(e) = &r
                    && let Ok(mut g) = f2.lock()
                {
                    *g = Err(e.clone());
                }
                // Every way out of this thread switches the torque off (and Drop does it again),
                // retried like any other transfer.
                let mut off = s.torque_off().map_err(|e| e.to_string());
                for _ in 1..SERVO_FAILURES_IN_A_ROW {
                    if off.is_ok() {
                        break;
                    }
                    off = s.torque_off().map_err(|e| e.to_string());
                }
                r.and(off)
            })
            .expect("spawn servo thread");
        Self {
            cmd,
            fb,
            stop,
            wake,
            thread: Some(thread),
        }
    }

    fn post(&self, c: ServoCommand) {
        if let Ok(mut g) = self.cmd.lock() {
            g.0 = c;
            g.1 += 1;
        }
        let _ = self.wake.send(());
    }

    fn feedback(&self) -> Result<ServoFeedback, String> {
        self.fb
            .lock()
            .map(|g| g.clone())
            .unwrap_or_else(|_| Err("servo state poisoned".into()))
    }

    /// Torque off and stop the thread; the result of switching the torque off.
    fn shutdown(&mut self) -> Result<(), String> {
        self.post(ServoCommand::default());
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.wake.send(());
        match self.thread.take() {
            Some(t) => t
                .join()
                .unwrap_or_else(|_| Err("servo thread panicked".into())),
            None => Ok(()),
        }
    }
}

impl Drop for ServoLink {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}

struct Outputs {
    offboard: Publisher<OffboardControlMode>,
    motors: Publisher<ActuatorMotors>,
    odometry: Option<Publisher<VehicleOdometry>>,
    status: Publisher<MissionStatus>,
    events: Publisher<MissionEvent>,
}

/// Install SIGINT and SIGTERM handlers that record the signal; returns the flag.
pub fn install_signal_flag() -> Arc<AtomicUsize> {
    let flag = Arc::new(AtomicUsize::new(0));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let _ = signal_hook::flag::register_usize(sig, flag.clone(), sig as usize);
    }
    flag
}

/// Run the runtime until it stops; prints progress on stderr.
pub fn run(cfg: &RuntimeConfig, signal: Arc<AtomicUsize>) -> (Stop, RunStats) {
    let mut stats = RunStats::default();
    if let Err(m) = cfg.validate() {
        return (Stop::Refused(m), stats);
    }
    let mut autopilot = match Autopilot::new(cfg.params) {
        Ok(a) => a,
        Err(e) => return (Stop::Refused(format!("onboard parameters: {e}")), stats),
    };
    let geometry = cfg.params.vehicle.rotors;
    // The servo first: a missing or wrong servo is refused before anything joins the bus.
    let mut servo = match &cfg.servo {
        Some(port) => {
            let m = cfg.params.manipulator;
            match Screwdriver::open(
                port,
                cfg.servo_baud,
                cfg.servo_id,
                m.current_limit(),
                m.speed_limit,
            ) {
                Ok(s) => Some(ServoLink::start(s)),
                Err(e) => return (Stop::Refused(e.to_string()), stats),
            }
        }
        None => None,
    };
    let stop = run_loop(
        cfg,
        &mut autopilot,
        &geometry,
        servo.as_ref(),
        &signal,
        &mut stats,
    );
    stats.calibration = Some(*autopilot.calibration());
    let stop = match stop {
        Ok(s) => s,
        Err(e) => Stop::Refused(e.0),
    };
    if let Some(s) = servo.as_mut()
        && let Err(e) = s.shutdown()
    {
        eprintln!("aeroscrew px4: warning: switching the servo torque off failed: {e}");
    }
    (stop, stats)
}

#[allow(clippy::too_many_lines)]
fn run_loop(
    cfg: &RuntimeConfig,
    autopilot: &mut Autopilot,
    geometry: &aeroscrew_onboard::control::allocation::RotorGeometry,
    servo: Option<&ServoLink>,
    signal: &AtomicUsize,
    stats: &mut RunStats,
) -> Result<Stop, DdsError> {
    let mut dds = Dds::new(cfg.domain_id, "px4_runtime")?;
    let be = qos_best_effort();
    let rel = qos_reliable(1);
    let (tx, rx) = mpsc::channel::<Event>();
    let imu_sub = dds.subscription::<SensorCombined>(
        topics::SENSOR_COMBINED,
        "px4_msgs/msg/SensorCombined",
        be.clone(),
    )?;
    let status_sub = dds.subscription::<VehicleStatus>(
        &msgs::versioned(topics::VEHICLE_STATUS, VehicleStatus::MESSAGE_VERSION),
        "px4_msgs/msg/VehicleStatus",
        be.clone(),
    )?;
    let mocap_sub = dds.subscription::<PoseStamped>(
        &cfg.mocap_topic,
        "geometry_msgs/msg/PoseStamped",
        be.clone(),
    )?;
    spawn_reader("imu", imu_sub, tx.clone(), Event::Imu);
    let mode_sub = dds.subscription::<VehicleControlMode>(
        &msgs::versioned(
            topics::VEHICLE_CONTROL_MODE,
            VehicleControlMode::MESSAGE_VERSION,
        ),
        "px4_msgs/msg/VehicleControlMode",
        be.clone(),
    )?;
    spawn_reader("status", status_sub, tx.clone(), Event::Status);
    spawn_reader("mode", mode_sub, tx.clone(), Event::ControlMode);
    spawn_reader("mocap", mocap_sub, tx, Event::Mocap);
    let out = Outputs {
        offboard: dds.publisher(
            topics::OFFBOARD_CONTROL_MODE,
            "px4_msgs/msg/OffboardControlMode",
            rel.clone(),
        )?,
        motors: dds.publisher(
            topics::ACTUATOR_MOTORS,
            "px4_msgs/msg/ActuatorMotors",
            rel.clone(),
        )?,
        odometry: match cfg.px4_odometry {
            Px4Odometry::Visual => Some(dds.publisher(
                topics::VEHICLE_VISUAL_ODOMETRY,
                "px4_msgs/msg/VehicleOdometry",
                rel,
            )?),
            Px4Odometry::Mocap => Some(dds.publisher(
                topics::VEHICLE_MOCAP_ODOMETRY,
                "px4_msgs/msg/VehicleOdometry",
                rel,
            )?),
            Px4Odometry::Off => None,
        },
        status: dds.publisher(
            topics::MISSION_STATUS,
            "aeroscrew_msgs/msg/MissionStatus",
            be,
        )?,
        events: dds.publisher(
            topics::MISSION_EVENTS,
            "aeroscrew_msgs/msg/MissionEvent",
            qos_reliable(100),
        )?,
    };
    let mut log = match &cfg.log {
        Some(p) => match crate::log::Log::create(p) {
            Ok(l) => Some(l),
            Err(e) => {
                return Ok(Stop::Refused(format!(
                    "cannot write `{}`: {e}",
                    p.display()
                )));
            }
        },
        None => None,
    };
    eprintln!(
        "aeroscrew px4: domain {}, waiting for {} and {}",
        cfg.domain_id,
        topics::SENSOR_COMBINED,
        cfg.mocap_topic
    );
    let mut lp = Loop::new(cfg, geometry, servo);
    let stop = lp.run(&rx, autopilot, &out, signal, stats, log.as_mut());
    stats.latency_p50_us = lp.latency.quantile_us(0.5);
    stats.latency_p99_us = lp.latency.quantile_us(0.99);
    stats.latency_max_us = lp.latency.max_us;
    // Tell listeners why the runtime stopped.
    let end = match &stop {
        Stop::MissionEnded(MissionEnd::Completed) => "completed",
        Stop::MissionEnded(MissionEnd::Aborted(_)) => "aborted",
        _ => "stopped",
    };
    let _ = out.events.publish(MissionEvent {
        timestamp: lp.last_stamp_us,
        t: lp.t_last,
        reason: stop.message(),
        end: end.into(),
        ..MissionEvent::default()
    });
    if let Some(l) = log
        && let Err(e) = l.finish()
    {
        eprintln!("aeroscrew px4: warning: log not written: {e}");
    }
    // Give the reliable end event a moment on the wire before the participant leaves.
    std::thread::sleep(Duration::from_millis(100));
    Ok(stop)
}

struct Loop<'a> {
    cfg: &'a RuntimeConfig,
    geometry: &'a aeroscrew_onboard::control::allocation::RotorGeometry,
    servo: Option<&'a ServoLink>,
    t0_us: Option<i64>,
    last_imu_us: Option<i64>,
    last_imu_rx: Option<Instant>,
    last_mocap_rx: Option<Instant>,
    pending_mocap: Option<MocapSample>,
    imu_dts: Vec<f64>,
    rate_checked: bool,
    armed: bool,
    offboard: bool,
    was_offboard: bool,
    mission_started: bool,
    mission_end: Option<MissionEnd>,
    aborted_by_runtime: bool,
    invalid_run: u32,
    /// PX4 time stamp of the newest vehicle_status or vehicle_control_mode, us.
    mode_stamp: u64,
    /// The IMU watchdog (set once the rate is known).
    imu_timeout: Duration,
    last_stamp_us: u64,
    t_last: f64,
    start: Instant,
    latency: LatencyHistogram,
}

impl<'a> Loop<'a> {
    fn new(
        cfg: &'a RuntimeConfig,
        geometry: &'a aeroscrew_onboard::control::allocation::RotorGeometry,
        servo: Option<&'a ServoLink>,
    ) -> Self {
        Self {
            cfg,
            geometry,
            servo,
            t0_us: None,
            last_imu_us: None,
            last_imu_rx: None,
            last_mocap_rx: None,
            pending_mocap: None,
            imu_dts: Vec::with_capacity(RATE_SAMPLES),
            rate_checked: false,
            armed: false,
            offboard: false,
            was_offboard: false,
            mission_started: false,
            mission_end: None,
            aborted_by_runtime: false,
            invalid_run: 0,
            mode_stamp: 0,
            imu_timeout: Duration::from_secs_f64(
                cfg.imu_timeout.unwrap_or(5.0 / cfg.params.rate_hz.0),
            ),
            last_stamp_us: 0,
            t_last: 0.0,
            start: Instant::now(),
            latency: LatencyHistogram::new(),
        }
    }

    fn ready(&self) -> bool {
        self.rate_checked && self.last_mocap_rx.is_some()
    }

    fn run(
        &mut self,
        rx: &Receiver<Event>,
        autopilot: &mut Autopilot,
        out: &Outputs,
        signal: &AtomicUsize,
        stats: &mut RunStats,
        mut log: Option<&mut crate::log::Log>,
    ) -> Stop {
        let mut announced = false;
        loop {
            let sig = signal.load(Ordering::Relaxed);
            if sig != 0 {
                return Stop::Signal(sig as i32);
            }
            let now = Instant::now();
            let imu_timeout = self.imu_timeout;
            // The watchdog: once streaming, the IMU must keep coming.
            if self.ready()
                && let Some(t) = self.last_imu_rx
            {
                let silent = now.duration_since(t);
                if silent > imu_timeout {
                    return Stop::ImuStale(silent.as_secs_f64());
                }
            }
            if self.ready()
                && let Some(t) = self.last_mocap_rx
            {
                let silent = now.duration_since(t).as_secs_f64();
                if silent > self.cfg.estimate_timeout {
                    return Stop::EstimateLost(silent);
                }
                if silent > self.cfg.mocap_timeout && !self.aborted_by_runtime {
                    self.aborted_by_runtime = true;
                    eprintln!(
                        "aeroscrew px4: no motion capture for {silent:.2} s: mission aborted, servo torque off"
                    );
                    let _ = out.events.publish(MissionEvent {
                        timestamp: self.last_stamp_us,
                        t: self.t_last,
                        reason: "mocap_stale".into(),
                        end: "".into(),
                        ..MissionEvent::default()
                    });
                }
            }
            if !self.ready()
                && let Some(w) = self.cfg.wait_timeout
                && self.start.elapsed().as_secs_f64() > w
            {
                let what = match (self.last_imu_rx.is_some(), self.last_mocap_rx.is_some()) {
                    (false, false) => "neither IMU nor motion capture",
                    (false, true) => "no IMU",
                    (true, false) => "no motion capture",
                    (true, true) => "IMU rate not yet measured",
                };
                return Stop::NoInputs(format!("{what} within {w} s"));
            }
            let wait = match (self.ready(), self.last_imu_rx) {
                (true, Some(t)) => {
                    (t + imu_timeout).saturating_duration_since(now) + Duration::from_micros(200)
                }
                _ => Duration::from_millis(20),
            };
            let ev = match rx.recv_timeout(wait) {
                Ok(e) => e,
                Err(RecvTimeoutError::Timeout) => continue,
                Err(RecvTimeoutError::Disconnected) => return Stop::ImuStale(f64::INFINITY),
            };
            match ev {
                Event::ControlMode(Ok(c), _) => {
                    if c.timestamp >= self.mode_stamp {
                        self.mode_stamp = c.timestamp;
                        self.armed = c.flag_armed;
                        self.offboard = c.takes_direct_actuators();
                    }
                    if self.mission_started && self.was_offboard && !(self.armed && self.offboard) {
                        return match self.mission_end {
                            Some(e) if !self.aborted_by_runtime => Stop::MissionEnded(e),
                            _ => Stop::LeftOffboard,
                        };
                    }
                }
                Event::ControlMode(Err(_), _) => stats.status_refused += 1,
                Event::Status(Ok(s), _) => {
                    // The newer of vehicle_status and vehicle_control_mode decides (the latter
                    // arrives sooner after a change: 50 Hz limit against 5 Hz).
                    if s.timestamp >= self.mode_stamp {
                        self.mode_stamp = s.timestamp;
                        self.armed = s.arming_state == VehicleStatus::ARMING_STATE_ARMED;
                        self.offboard = s.nav_state == VehicleStatus::NAVIGATION_STATE_OFFBOARD;
                    }
                    if s.vehicle_type != 0
                        && s.vehicle_type != VehicleStatus::VEHICLE_TYPE_ROTARY_WING
                    {
                        return Stop::Refused(format!(
                            "vehicle_status reports vehicle_type {} (not a rotary wing)",
                            s.vehicle_type
                        ));
                    }
                    if self.mission_started && self.was_offboard && !(self.armed && self.offboard) {
                        return match self.mission_end {
                            Some(e) if !self.aborted_by_runtime => Stop::MissionEnded(e),
                            _ => Stop::LeftOffboard,
                        };
                    }
                }
                Event::Status(Err(_), _) => stats.status_refused += 1,
                Event::Mocap(Ok(p), rx_t) => self.on_mocap(&p, rx_t, out, stats),
                Event::Mocap(Err(_), _) => stats.mocap_refused += 1,
                Event::Imu(Err(_), _) => stats.imu_refused += 1,
                Event::Imu(Ok(m), rx_t) => {
                    let Some(imu) = self.on_imu(&m, rx_t, stats) else {
                        continue;
                    };
                    if !self.rate_checked {
                        if let Err(m) = self.check_rate(autopilot) {
                            return Stop::Refused(m);
                        }
                        continue;
                    }
                    if !self.ready() {
                        continue;
                    }
                    if !announced {
                        announced = true;
                        eprintln!(
                            "aeroscrew px4: IMU and motion capture in; streaming offboard (direct actuators); waiting for the pilot to arm and switch to offboard"
                        );
                    }
                    if let Some(s) = self.period(
                        imu,
                        m.timestamp,
                        rx_t,
                        autopilot,
                        out,
                        stats,
                        log.as_deref_mut(),
                    ) {
                        return s;
                    }
                }
            }
        }
    }

    fn on_imu(
        &mut self,
        m: &SensorCombined,
        rx_t: Instant,
        stats: &mut RunStats,
    ) -> Option<ImuSample> {
        let finite = m
            .accelerometer_m_s2
            .iter()
            .chain(m.gyro_rad.iter())
            .all(|x| x.is_finite());
        if !finite
            || m.accelerometer_timestamp_relative == SensorCombined::RELATIVE_TIMESTAMP_INVALID
        {
            stats.imu_refused += 1;
            return None;
        }
        let t_us = m.timestamp as i64 + m.accelerometer_timestamp_relative as i64;
        if let Some(last) = self.last_imu_us
            && t_us <= last
        {
            stats.imu_refused += 1;
            return None;
        }
        if let Some(last) = self.last_imu_us
            && self.imu_dts.len() < RATE_SAMPLES
        {
            self.imu_dts.push((t_us - last) as f64 * 1e-6);
        }
        self.last_imu_us = Some(t_us);
        if self.ready()
            && let Some(prev) = self.last_imu_rx
        {
            let gap = rx_t.saturating_duration_since(prev).as_secs_f64() * 1e3;
            stats.imu_silence_max_ms = stats.imu_silence_max_ms.max(gap);
        }
        self.last_imu_rx = Some(rx_t);
        let t0 = *self.t0_us.get_or_insert(t_us);
        let t = (t_us - t0) as f64 * 1e-6;
        Some(ImuSample {
            t,
            accel_b: frames::frd_to_b(m.accelerometer_m_s2),
            gyro_b: frames::frd_to_b(m.gyro_rad),
        })
    }

    /// Once [`RATE_SAMPLES`] intervals are in: the rate the samples arrive at (mean over their time stamps),
    /// the control rate for it ([`control_rate`]; the onboard software is rebuilt for it when it
    /// differs from `onboard.rate_hz`: nothing has stepped yet) and the IMU watchdog.
    fn check_rate(&mut self, autopilot: &mut Autopilot) -> Result<(), String> {
        if self.imu_dts.len() < RATE_SAMPLES {
            return Ok(());
        }
        // The mean of the middle 80 %: PX4's stock stream alternates 8 and 12 ms (the median
        // would be either), and a lost sample or a hiccup at the start does not count.
        let mut d = self.imu_dts.clone();
        d.sort_by(f64::total_cmp);
        let cut = d.len() / 10;
        let mid = &d[cut..d.len() - cut];
        let measured = mid.len() as f64 / mid.iter().sum::<f64>();
        let configured = self.cfg.params.rate_hz.0;
        let rate = control_rate(measured, configured)?;
        if rate != configured {
            let mut p = self.cfg.params;
            p.rate_hz = aeroscrew_onboard::params::Rate(rate);
            *autopilot =
                Autopilot::new(p).map_err(|e| format!("onboard parameters at {rate} Hz: {e}"))?;
            eprintln!(
                "aeroscrew px4: sensor_combined arrives at {measured:.1} Hz (onboard.rate_hz is {configured} Hz): the onboard software runs at {rate} Hz, each period the interval of its sample"
            );
        }
        let longest = self.imu_dts.iter().copied().fold(0.0, f64::max);
        match self.cfg.imu_timeout {
            Some(t) => {
                check_imu_timeout(t, rate)?;
                if t < 1.5 * longest {
                    return Err(format!(
                        "--imu-timeout {t} s is shorter than 1.5 times the longest interval between the first IMU samples ({:.1} ms)",
                        longest * 1e3
                    ));
                }
            }
            None => self.imu_timeout = Duration::from_secs_f64((5.0 / rate).max(1.5 * longest)),
        }
        self.rate_checked = true;
        Ok(())
    }

    fn on_mocap(&mut self, p: &PoseStamped, rx_t: Instant, out: &Outputs, stats: &mut RunStats) {
        let pos = [p.pose.position.x, p.pose.position.y, p.pose.position.z];
        let o = p.pose.orientation;
        let Some((p_wb, q_wb)) = self.cfg.mocap_frame.pose_to_w(pos, [o.x, o.y, o.z, o.w]) else {
            stats.mocap_refused += 1;
            return;
        };
        let Some(t0) = self.t0_us else {
            // Before the first IMU sample there is no clock to put the pose on.
            self.last_mocap_rx = Some(rx_t);
            return;
        };
        let now_us = self.last_imu_us.unwrap_or(t0);
        let t_capture = (now_us - t0) as f64 * 1e-6 - self.cfg.mocap_latency;
        self.pending_mocap = Some(MocapSample {
            t_capture,
            p_wb,
            q_wb,
        });
        self.last_mocap_rx = Some(rx_t);
        if self.ready()
            && let Some(odometry) = &out.odometry
        {
            let _ = odometry.publish(px4_odometry(
                now_us.max(0) as u64,
                self.cfg.mocap_latency,
                &p_wb,
                &q_wb,
                &self.cfg.params.ekf,
            ));
        }
    }

    fn servo_feedback(&self) -> Result<ServoFeedback, String> {
        match self.servo {
            Some(s) => s.feedback(),
            None => Ok(ServoFeedback::default()),
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn period(
        &mut self,
        imu: ImuSample,
        stamp_us: u64,
        rx_t: Instant,
        autopilot: &mut Autopilot,
        out: &Outputs,
        stats: &mut RunStats,
        log: Option<&mut crate::log::Log>,
    ) -> Option<Stop> {
        self.last_stamp_us = stamp_us;
        self.t_last = imu.t;
        let heartbeat = OffboardControlMode {
            timestamp: stamp_us,
            direct_actuator: true,
            ..OffboardControlMode::default()
        };
        let flying = self.armed && self.offboard;
        if flying {
            self.was_offboard = true;
        }
        if !flying {
            if self.mission_started {
                return Some(Stop::LeftOffboard);
            }
            // Waiting for the pilot: the heartbeat only, so that PX4 accepts offboard. No
            // actuator_motors: PX4's control allocator publishes the same uORB topic while it
            // flies in any other mode, and the mixer would take both.
            let _ = out.offboard.publish(heartbeat);
            return None;
        }
        if !self.mission_started {
            self.mission_started = true;
            eprintln!("aeroscrew px4: armed and in offboard: mission started");
        }
        let fb = match self.servo_feedback() {
            Ok(f) => f,
            Err(e) => return Some(Stop::ServoFailed(e)),
        };
        let inputs = Inputs {
            t: imu.t,
            imu: Some(imu),
            mocap: self.pending_mocap.take(),
            servo: fb,
        };
        let o = autopilot.step(&inputs);
        stats.periods += 1;
        match motors::to_actuator_controls(&o.rotor_speeds, self.geometry) {
            Ok(control) => {
                self.invalid_run = 0;
                let _ = out.motors.publish(ActuatorMotors {
                    timestamp: stamp_us,
                    timestamp_sample: stamp_us,
                    reversible_flags: 0,
                    control,
                });
                self.latency.add(rx_t.elapsed());
                let _ = out.offboard.publish(heartbeat);
                stats.commands_published += 1;
                if let Some(l) = log {
                    l.period(stamp_us, autopilot, &control);
                }
            }
            Err(e) => {
                stats.commands_refused += 1;
                self.invalid_run += 1;
                if self.invalid_run >= 5 {
                    return Some(Stop::InvalidCommands(e.to_string()));
                }
            }
        }
        let servo_cmd = if self.aborted_by_runtime || self.mission_end.is_some() {
            ServoCommand::default()
        } else {
            o.servo
        };
        if let Some(s) = self.servo {
            s.post(servo_cmd);
        }
        if let Some(tr) = o.transition {
            stats.transitions += 1;
            eprintln!(
                "aeroscrew px4: {:9.3}  {:<20} -> {:<20} {}",
                imu.t,
                tr.from.as_str(),
                tr.to.as_str(),
                tr.reason.as_str()
            );
            let _ = out.events.publish(MissionEvent {
                timestamp: stamp_us,
                t: imu.t,
                from: tr.from.as_str().into(),
                to: tr.to.as_str().into(),
                reason: tr.reason.as_str().into(),
                end: "".into(),
            });
        }
        if let Some(e) = o.end
            && self.mission_end.is_none()
        {
            self.mission_end = Some(e);
            let (end, reason) = match e {
                MissionEnd::Completed => ("completed", "completed".to_string()),
                MissionEnd::Aborted(r) => ("aborted", r.as_str().to_string()),
            };
            eprintln!(
                "aeroscrew px4: mission ended: {end} ({reason}); holding at home until the pilot leaves offboard"
            );
            let _ = out.events.publish(MissionEvent {
                timestamp: stamp_us,
                t: imu.t,
                reason,
                end: end.into(),
                ..MissionEvent::default()
            });
        }
        let tel = autopilot.telemetry();
        let _ = out.status.publish(MissionStatus {
            timestamp: stamp_us,
            t: imu.t,
            state: o.state.as_str().into(),
            alpha_c: tel.contact.confidence,
            alpha_h: tel.hole.confidence,
            contact_force_w: [tel.f_contact_w.x, tel.f_contact_w.y, tel.f_contact_w.z],
            p_ht: [tel.p_ht.x, tel.p_ht.y, tel.p_ht.z],
            servo_enabled: servo_cmd.enabled,
            servo_current: fb.current,
            servo_position: fb.position,
        });
        None
    }
}

/// A motion-capture pose as PX4's `VehicleOdometry` for EKF2's external vision: position and
/// attitude in PX4's local frame (`POSE_FRAME_FRD`: z down, the lab's own heading), no
/// velocity (NaN: not fused), variances from the onboard EKF's model of the motion capture
/// (EKF2 takes the larger of these and `EKF2_EVP_NOISE` / `EKF2_EVA_NOISE` with
/// `EKF2_EV_NOISE_MD 0`), quality 100 (a valid motion-capture fix), `timestamp` the newest IMU
/// sample's PX4 time and `timestamp_sample` the capture time, `mocap_latency` s earlier (so
/// PX4's `EKF2_EV_DELAY` is 0: EKF2 subtracts it from `timestamp_sample` again).
pub fn px4_odometry(
    now_us: u64,
    mocap_latency: f64,
    p_wb: &aeroscrew_onboard::math::Vec3,
    q_wb: &aeroscrew_onboard::math::Quat,
    ekf: &aeroscrew_onboard::estimation::EkfParams,
) -> VehicleOdometry {
    let pv = (ekf.mocap_position_noise * ekf.mocap_position_noise) as f32;
    let av = (ekf.mocap_attitude_noise * ekf.mocap_attitude_noise) as f32;
    VehicleOdometry {
        timestamp: now_us,
        timestamp_sample: now_us.saturating_sub((mocap_latency * 1e6).round() as u64),
        pose_frame: VehicleOdometry::POSE_FRAME_FRD,
        position: frames::w_to_local(p_wb),
        q: frames::q_wb_to_px4(q_wb),
        velocity_frame: VehicleOdometry::VELOCITY_FRAME_FRD,
        velocity: [f32::NAN; 3],
        angular_velocity: [f32::NAN; 3],
        position_variance: [pv; 3],
        orientation_variance: [av; 3],
        velocity_variance: [f32::NAN; 3],
        reset_counter: 0,
        quality: 100,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_runtime_flies_at_the_rate_that_arrives_or_names_the_firmware_change() {
        // Agreeing within 10 %: the configured rate.
        assert_eq!(control_rate(245.0, 250.0), Ok(250.0));
        // Stock PX4 v1.17 over DDS with onboard.rate_hz 250: flown at 100 Hz.
        assert_eq!(control_rate(100.4, 250.0), Ok(100.0));
        // Too slow for what was measured to fly: refused, naming the sc250 patch.
        let e = control_rate(50.0, 250.0).unwrap_err();
        assert!(
            e.contains("arrives at 50 Hz") && e.contains("rate_limit: 250."),
            "{e}"
        );
        assert!(control_rate(f64::NAN, 250.0).is_err());
    }

    #[test]
    fn odometry_for_ekf2_is_frd_with_the_capture_time_and_the_mocap_variances() {
        // A body 1 m east of the origin (+x_W), 2 m up, level, facing the wall (-x_W: west).
        let ekf = aeroscrew_onboard::estimation::EkfParams::default();
        let p = aeroscrew_onboard::math::Vec3::new(1.0, 0.0, 2.0);
        let o = px4_odometry(
            5_000_000,
            0.01,
            &p,
            &aeroscrew_onboard::math::Quat::identity(),
            &ekf,
        );
        assert_eq!(o.pose_frame, VehicleOdometry::POSE_FRAME_FRD);
        // North 0, east 1, down -2.
        assert_eq!(o.position, [0.0, 1.0, -2.0]);
        assert_eq!(o.timestamp, 5_000_000);
        assert_eq!(o.timestamp_sample, 4_990_000);
        // 0.5 mm and 2 mrad, squared.
        approx::assert_relative_eq!(o.position_variance[0], 2.5e-7, max_relative = 1e-6);
        approx::assert_relative_eq!(o.orientation_variance[2], 4e-6, max_relative = 1e-6);
        assert!(o.velocity.iter().all(|v| v.is_nan()));
        assert_eq!(o.quality, 100);
        // Heading west: yaw -90 deg about down, q = (cos -45, 0, 0, sin -45).
        approx::assert_relative_eq!(
            o.q[0].abs(),
            std::f32::consts::FRAC_1_SQRT_2,
            epsilon = 1e-6
        );
        approx::assert_relative_eq!(
            o.q[3] * o.q[0].signum(),
            -std::f32::consts::FRAC_1_SQRT_2,
            epsilon = 1e-6
        );
    }

    #[test]
    fn latency_histogram_quantiles() {
        let mut h = LatencyHistogram::new();
        assert_eq!(h.quantile_us(0.5), 0.0);
        // 98 samples at 105 us, one at 1 ms, one beyond the last bin (0.2 s).
        for _ in 0..98 {
            h.add(Duration::from_micros(105));
        }
        h.add(Duration::from_millis(1));
        h.add(Duration::from_millis(200));
        assert_eq!(h.quantile_us(0.5), 110.0);
        assert_eq!(h.quantile_us(0.98), 110.0);
        assert_eq!(h.quantile_us(0.99), 1010.0);
        assert!((h.quantile_us(1.0) - 200_000.0).abs() < 1e-6);
        assert!((h.max_us - 200_000.0).abs() < 1e-6);
    }
}
