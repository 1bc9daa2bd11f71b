//! `aeroscrew px4` (the runtime on PX4's ROS 2 interface) and `aeroscrew vehicle` (the simulator
//! as a stand-in PX4 vehicle on the same wire).

use crate::args::{ScenarioArgs, parse_point};
use crate::fly::flight_json;
use crate::scenario::{EXIT_BAD_INPUT, load_config, load_flight};
use aeroscrew_onboard::math::Vec3;
use aeroscrew_px4::frames::{MocapAxes, MocapFrame};
use aeroscrew_px4::msgs::topics;
use aeroscrew_px4::runtime::{self, RuntimeConfig};
use aeroscrew_px4::vehicle::{self, VehicleConfig};
use aeroscrew_sim::FlightSpec;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

fn parse_xyz(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    if v.len() != 3 {
        return Err(format!("expected X,Y,Z in metres, got `{s}`"));
    }
    let mut out = [0.0; 3];
    for (o, p) in out.iter_mut().zip(v) {
        *o = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("`{p}` is not a finite number"))?;
    }
    Ok(out)
}

/// Options of the motion-capture frame, shared by `px4` and `vehicle`.
#[derive(Args, Debug, Clone)]
pub struct MocapArgs {
    /// Motion-capture topic (`geometry_msgs/msg/PoseStamped`).
    #[arg(long, value_name = "TOPIC", default_value = topics::DEFAULT_MOCAP)]
    pub mocap_topic: String,
    /// Axes of the motion-capture frame and rigid body: `enu` (z up, body FLU with x along the
    /// tool; vrpn_mocap) or `ned` (z down, body FRD).
    #[arg(long, value_enum, default_value_t = MocapAxes::Enu)]
    pub mocap_frame: MocapAxes,
    /// Yaw of the motion-capture frame in W, degrees.
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    pub mocap_yaw: f64,
    /// Origin of the motion-capture frame in W, X,Y,Z in metres.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_xyz, allow_hyphen_values = true)]
    pub mocap_origin: Option<[f64; 3]>,
}

impl MocapArgs {
    fn frame(&self) -> MocapFrame {
        MocapFrame {
            axes: self.mocap_frame,
            yaw: self.mocap_yaw.to_radians(),
            origin_w: self
                .mocap_origin
                .map(|o| Vec3::new(o[0], o[1], o[2]))
                .unwrap_or_default(),
        }
    }
}

/// `px4` options.
#[derive(Args, Debug, Clone)]
pub struct Px4Args {
    /// DDS domain (PX4's UXRCE_DDS_DOM_ID).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub domain_id: u16,
    /// Motion capture.
    #[command(flatten)]
    pub mocap: MocapArgs,
    /// Capture-to-arrival delay of a pose, s.
    #[arg(long, value_name = "S", default_value_t = 0.01)]
    pub mocap_latency: f64,
    /// Screwdriver servo port (U2D2), e.g. /dev/ttyUSB0.
    #[arg(long, value_name = "PORT")]
    pub servo: Option<PathBuf>,
    /// Fly without the screwdriver (the mission cannot tighten a screw).
    #[arg(long)]
    pub no_servo: bool,
    /// Servo ID.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub servo_id: u8,
    /// Servo baud rate.
    #[arg(long, value_name = "BAUD", default_value_t = 1_000_000)]
    pub servo_baud: u32,
    /// Onboard parameters (TOML, as `fly --config`).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Where the mission believes the hole is (the search-pattern centre), Y,Z in metres from the
    /// plate centre (as `fly --expected`).
    #[arg(long, value_name = "Y,Z", value_parser = parse_point, allow_hyphen_values = true)]
    pub expected: Option<[f64; 2]>,
    /// Turn the wrench coupling (13) off (as `fly --no-coupling`).
    #[arg(long)]
    pub no_coupling: bool,
    /// Record the mission as MCAP.
    #[arg(long, value_name = "FILE.mcap")]
    pub log: Option<PathBuf>,
    /// Longest IMU silence before streaming stops, s (default: five periods of the rate the IMU
    /// arrives at: 20 ms at 250 Hz, 50 ms at stock PX4 v1.17's 100 Hz).
    #[arg(long, value_name = "S")]
    pub imu_timeout: Option<f64>,
    /// Longest motion-capture silence before the mission is aborted, s.
    #[arg(long, value_name = "S", default_value_t = 0.5)]
    pub mocap_timeout: f64,
    /// Longest motion-capture silence before streaming stops, s.
    #[arg(long, value_name = "S", default_value_t = 1.5)]
    pub estimate_timeout: f64,
    /// Give up waiting for IMU and motion capture after this long, s (default: wait).
    #[arg(long, value_name = "S")]
    pub wait_timeout: Option<f64>,
    /// Print the PX4 parameter file of the configured vehicle (CA_ROTOR* geometry, outputs in
    /// the motor order, offboard-loss behaviour, EKF2 on the motion capture) and exit.
    #[arg(long)]
    pub print_px4_params: bool,
    /// Where the poses go for PX4's own estimator: `visual` (/fmu/in/vehicle_visual_odometry,
    /// what EKF2 fuses), `mocap` (/fmu/in/vehicle_mocap_odometry, LPE's) or `off`.
    #[arg(long, value_enum, default_value_t = aeroscrew_px4::runtime::Px4Odometry::Visual)]
    pub px4_odometry: aeroscrew_px4::runtime::Px4Odometry,
    /// Run under real-time scheduling: SCHED_FIFO at priority PRIO (1-99) with the memory
    /// locked, as PX4 runs its own tasks on Linux, so that other work on the ground computer
    /// cannot delay a control period. Needs root or CAP_SYS_NICE and CAP_IPC_LOCK; refused
    /// (exit 2) when not granted.
    #[arg(long, value_name = "PRIO")]
    pub realtime: Option<i32>,
    /// Keep the runtime and all its threads on CPU N (keep other work off it, e.g. with
    /// `taskset`, for the latency of `--realtime` to hold under load).
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
}

/// `vehicle` options.
#[derive(Args, Debug, Clone)]
pub struct VehicleArgs {
    /// Seed of every random draw.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// True hole position, Y,Z in metres from the plate centre (default: drawn from the seed).
    #[arg(long, value_name = "Y,Z", value_parser = parse_point, allow_hyphen_values = true)]
    pub hole: Option<[f64; 2]>,
    /// Scenario options (as `fly`).
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Start the TCP in front of this point instead of the expected hole, Y,Z in metres.
    #[arg(long, value_name = "Y,Z", value_parser = parse_point, allow_hyphen_values = true)]
    pub start: Option<[f64; 2]>,
    /// DDS domain.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub domain_id: u16,
    /// Motion capture.
    #[command(flatten)]
    pub mocap: MocapArgs,
    /// Run K times faster than real time (the runtime follows the time stamps).
    #[arg(long, value_name = "K", default_value_t = 1.0)]
    pub speed: f64,
    /// Put a symlink to the emulated Dynamixel's pseudo-terminal at PATH.
    #[arg(long, value_name = "PATH")]
    pub servo_link: Option<PathBuf>,
    /// Emulated servo ID.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub servo_id: u8,
    /// Print one JSON object (the fields of `fly --json`, plus `vehicle`) at the end.
    #[arg(long)]
    pub json: bool,
    /// Test: the pilot leaves offboard this many simulated seconds after offboard engaged.
    #[arg(long, value_name = "S")]
    pub leave_offboard_at: Option<f64>,
    /// Test: the IMU stream stops this many simulated seconds after offboard engaged.
    #[arg(long, value_name = "S")]
    pub imu_stop_at: Option<f64>,
    /// Test: the motion-capture stream stops this many simulated seconds after offboard engaged.
    #[arg(long, value_name = "S")]
    pub mocap_stop_at: Option<f64>,
    /// Test: 0.2 s of NaN samples and undecodable messages, this many simulated seconds after
    /// offboard engaged.
    #[arg(long, value_name = "S")]
    pub garbage_at: Option<f64>,
    /// Give up when offboard has not engaged after this many real seconds.
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    pub wait_timeout: f64,
    /// Lockstep (as PX4's SITL): each IMU sample's step waits for the runtime's command of that
    /// control period (at most 0.25 s), so a loaded machine slows the simulation instead of
    /// delaying the control.
    #[arg(long)]
    pub lockstep: bool,
    /// Be PX4 SITL's physics engine over MAVLink HIL instead of a stand-in PX4: listen at
    /// HOST:PORT (default 127.0.0.1:4560, PX4's simulator_mavlink port for instance 0) for PX4
    /// (e.g. airframe 10016 with the parameters of `aeroscrew px4 --print-px4-params`), and
    /// pilot it over its MAVLink API link (--pilot-link): position mode, arm, take off from the
    /// pad to the home pose, offboard.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, default_missing_value = "127.0.0.1:4560")]
    pub sitl: Option<String>,
    /// With --sitl: PX4's MAVLink API link (UDP 14580 + instance in PX4 SITL).
    #[arg(long, value_name = "HOST:PORT", default_value = "127.0.0.1:14580")]
    pub pilot_link: String,
    /// With --sitl: the pad the vehicle starts on lies this far below the home pose, m.
    #[arg(long, value_name = "M", default_value_t = 0.3)]
    pub pad_drop: f64,
    /// With --sitl: simulated seconds of steady hover before the pilot switches to offboard.
    #[arg(long, value_name = "S", default_value_t = 2.0)]
    pub hover_before_offboard: f64,
    /// With --sitl: also send each motion-capture pose to PX4's EKF2
    /// (/fmu/in/vehicle_visual_odometry), as a motion-capture bridge apart from the runtime
    /// would, so that EKF2 keeps its external vision when the runtime stops.
    #[arg(long)]
    pub mocap_to_px4: bool,
    /// With --sitl: simulated seconds the flight goes on after offboard ended (PX4 flying).
    #[arg(long, value_name = "S", default_value_t = 2.0)]
    pub after_offboard: f64,
}

fn refuse(m: &str) -> ExitCode {
    eprintln!("error: {m}");
    ExitCode::from(EXIT_BAD_INPUT)
}

/// Run `px4`.
pub fn run_px4(a: &Px4Args) -> ExitCode {
    let scenario = ScenarioArgs {
        config: a.config.clone(),
        expected: a.expected,
        no_coupling: a.no_coupling,
        ..ScenarioArgs::default()
    };
    let cfg = match load_config(&scenario) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if a.print_px4_params {
        let lines = aeroscrew_px4::px4_params::parameter_file(&cfg.onboard_params());
        print!("{}", aeroscrew_px4::px4_params::to_text(&lines));
        return ExitCode::SUCCESS;
    }
    let servo = match (&a.servo, a.no_servo) {
        (Some(_), true) => return refuse("--servo and --no-servo contradict each other"),
        (None, false) => {
            return refuse(
                "no screwdriver: give --servo PORT (the U2D2), or --no-servo to fly without it",
            );
        }
        (s, _) => s.clone(),
    };
    let mut rc = RuntimeConfig::new(cfg.onboard_params());
    rc.domain_id = a.domain_id;
    rc.mocap_topic = a.mocap.mocap_topic.clone();
    rc.mocap_frame = a.mocap.frame();
    rc.mocap_latency = a.mocap_latency;
    rc.servo = servo;
    rc.servo_id = a.servo_id;
    rc.servo_baud = a.servo_baud;
    rc.log = a.log.clone();
    rc.imu_timeout = a.imu_timeout;
    rc.mocap_timeout = a.mocap_timeout;
    rc.estimate_timeout = a.estimate_timeout;
    rc.wait_timeout = a.wait_timeout;
    rc.px4_odometry = a.px4_odometry;
    if let Err(m) = rc.validate() {
        return refuse(&m);
    }
    // Before any thread starts, so that the DDS stack's threads inherit them.
    if let Some(c) = a.cpu
        && let Err(m) = aeroscrew_px4::realtime::pin_to_cpu(c)
    {
        return refuse(&format!("--cpu {c}: {m}"));
    }
    if let Some(p) = a.realtime
        && let Err(m) = aeroscrew_px4::realtime::make_realtime(p)
    {
        return refuse(&format!("--realtime {p}: {m}"));
    }
    let signal = runtime::install_signal_flag();
    let (stop, stats) = runtime::run(&rc, signal);
    let code = stop.exit_code();
    if code == EXIT_BAD_INPUT {
        eprintln!("error: {}", stop.message());
    } else {
        eprintln!("aeroscrew px4: {}", stop.message());
        eprintln!(
            "aeroscrew px4: {}",
            serde_json::to_string(&stats).unwrap_or_default()
        );
    }
    ExitCode::from(code)
}

/// Run `vehicle`.
pub fn run_vehicle(a: &VehicleArgs) -> ExitCode {
    let (cfg, fault) = match load_flight(&a.scenario, a.hole) {
        Ok(f) => f,
        Err(code) => return code,
    };
    if !(a.speed.is_finite() && a.speed > 0.0 && a.speed <= 100.0) {
        return refuse("--speed must be a number in (0, 100]");
    }
    // The stand-in steps its world itself: the flight's randomized world is drawn here.
    let cfg = match cfg.randomize.draw(&cfg, a.seed) {
        Ok((c, _)) => c,
        Err(e) => {
            return refuse(&format!(
                "seed {} draws a world that cannot be flown: {e}",
                a.seed
            ));
        }
    };
    let mut spec = FlightSpec {
        config: cfg,
        seed: a.seed,
        hole: a.hole,
        start: a.start,
        record: false,
    };
    if let Some(f) = fault {
        f.apply(&mut spec);
    }
    let vc = VehicleConfig {
        spec,
        domain_id: a.domain_id,
        mocap_topic: a.mocap.mocap_topic.clone(),
        mocap_frame: a.mocap.frame(),
        speed: a.speed,
        servo_link: a.servo_link.clone(),
        servo_id: a.servo_id,
        leave_offboard_at: a.leave_offboard_at,
        imu_stop_at: a.imu_stop_at,
        mocap_stop_at: a.mocap_stop_at,
        garbage_at: a.garbage_at,
        wait_timeout: a.wait_timeout,
        lockstep: a.lockstep,
    };
    let signal = runtime::install_signal_flag();
    if let Some(listen) = &a.sitl {
        let checks = [
            (
                a.pad_drop.is_finite() && (0.05..=2.0).contains(&a.pad_drop),
                "--pad-drop must be in [0.05, 2] m",
            ),
            (
                a.hover_before_offboard.is_finite()
                    && (0.0..=60.0).contains(&a.hover_before_offboard),
                "--hover-before-offboard must be in [0, 60] s",
            ),
            (
                a.after_offboard.is_finite() && (0.0..=600.0).contains(&a.after_offboard),
                "--after-offboard must be in [0, 600] s",
            ),
            (
                a.leave_offboard_at
                    .is_none_or(|s| s.is_finite() && (0.0..=600.0).contains(&s)),
                "--leave-offboard-at must be in [0, 600] s",
            ),
            (
                a.imu_stop_at.is_none()
                    && a.mocap_stop_at.is_none()
                    && a.garbage_at.is_none()
                    && !a.lockstep,
                "--imu-stop-at, --mocap-stop-at, --garbage-at and --lockstep are the stand-in's; with --sitl PX4 is the vehicle",
            ),
        ];
        for (ok, m) in checks {
            if !ok {
                return refuse(m);
            }
        }
        let sc = aeroscrew_px4::sitl::SitlConfig {
            vehicle: vc,
            listen: listen.clone(),
            pilot_link: a.pilot_link.clone(),
            pad_drop: a.pad_drop,
            after_offboard_s: a.after_offboard,
            hover_before_offboard_s: a.hover_before_offboard,
            leave_offboard_after_s: a.leave_offboard_at,
            mocap_to_px4: a.mocap_to_px4,
        };
        let r = match aeroscrew_px4::sitl::run(&sc, &signal) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(3);
            }
        };
        return report_vehicle(a.json, &r.flight, "sitl", serde_json::to_value(&r.report));
    }
    let r = match vehicle::run(&vc, &signal) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(3);
        }
    };
    report_vehicle(
        a.json,
        &r.flight,
        "vehicle",
        serde_json::to_value(&r.report),
    )
}

fn report_vehicle(
    json: bool,
    f: &aeroscrew_sim::FlightResult,
    key: &str,
    report: Result<serde_json::Value, serde_json::Error>,
) -> ExitCode {
    if json {
        let mut v = flight_json(f);
        v[key] = report.unwrap_or_default();
        println!("{v}");
    } else {
        println!(
            "aeroscrew vehicle: outcome {}{}, screwed in {}, mission time {:.2} s",
            f.outcome.as_str(),
            f.reason
                .as_ref()
                .map(|s| format!(" ({s})"))
                .unwrap_or_default(),
            f.screwed_in,
            f.mission_time_s
        );
        for t in &f.transitions {
            println!("{:>9.3}  {:<20} {:<20} {}", t.t, t.from, t.to, t.reason);
        }
    }
    if f.outcome == aeroscrew_sim::Outcome::Success {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
