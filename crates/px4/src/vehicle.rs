//! `aeroscrew vehicle`: the simulator as a stand-in PX4 vehicle on the wire a real one speaks.
//!
//! The world of `fly` ([`World`], same seed, hole, config and faults) is stepped at its physics
//! rate in real time (or `speed` times faster) and publishes what PX4 and `vrpn_mocap` would:
//! `sensor_combined` (FRD) as each IMU sample is delivered, `vehicle_status_v1` (and `vehicle_control_mode`) at 5 Hz and on
//! every change, and the poses as `geometry_msgs/PoseStamped` as each is delivered (stamped with
//! its capture time on a clock of its own). The screwdriver is a Dynamixel emulated on a
//! pseudo-terminal ([`crate::dxl_emulator`]) whose registers drive the simulated servo.
//!
//! It plays PX4 and the pilot: the vehicle starts armed, holding its pose in position mode (a
//! pose controller on the truth stands in for PX4's); once `offboard_control_mode` with
//! `direct_actuator` has streamed with no gap over 0.5 s (2 Hz) for 1 s, the pilot switches to
//! offboard and the rotors follow `actuator_motors`. Without `offboard_control_mode` for
//! `COM_OF_LOSS_T` (1 s) the offboard-loss failsafe switches to position mode and holds. After
//! the mission's end event (completed or aborted; not the runtime's "stopped", after which the
//! failsafe acts) the pilot switches back to position mode 1 s later. The flight is
//! judged from the truth as `fly` judges it ([`Judge`]) 2 s after offboard ends.

use crate::dds::{Dds, DdsError, qos_best_effort, qos_reliable, spawn_reader};
use crate::dxl_emulator::{ControlTable, Emulator};
use crate::frames::{self, MocapFrame};
use crate::motors::MOTOR_ROTOR;
use crate::msgs::{
    self, ActuatorMotors, Header, MissionEvent, OffboardControlMode, Point, Pose, PoseStamped,
    Quaternion, SensorCombined, Time, VehicleControlMode, VehicleStatus, topics,
};
use aeroscrew_onboard::control::pose::{PoseEstimate, PoseSetpoint};
use aeroscrew_onboard::control::{Allocator, PoseController};
use aeroscrew_onboard::math::{Mat3, Vec3, diag3};
use aeroscrew_onboard::mission::fsm::{MissionEnd, Reason};
use aeroscrew_onboard::{MissionState, ServoCommand};
use aeroscrew_sim::flight::{Judge, drawn_hole};
use aeroscrew_sim::world::World;
use aeroscrew_sim::{FlightResult, FlightSpec, Outcome};
use nalgebra::Vector6;
use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// PX4's time stamps count from its boot; the stand-in booted this long before the flight, us.
pub const BOOT_US: u64 = 5_000_000;
/// `COM_OF_LOSS_T`: offboard signal loss before the failsafe, s (PX4's default).
pub const OFFBOARD_LOSS_S: f64 = 1.0;
/// Longest gap that still counts as streaming (2 Hz), s.
pub const STREAM_GAP_S: f64 = 0.5;
/// Streaming needed before offboard is accepted, s.
pub const STREAM_BEFORE_OFFBOARD_S: f64 = 1.0;

/// Stand-in vehicle settings.
#[derive(Clone, Debug)]
pub struct VehicleConfig {
    /// The flight (config, seed, hole, start; faults applied).
    pub spec: FlightSpec,
    /// DDS domain.
    pub domain_id: u16,
    /// Motion-capture topic.
    pub mocap_topic: String,
    /// The frame the motion capture reports in.
    pub mocap_frame: MocapFrame,
    /// Time factor: 1 = real time.
    pub speed: f64,
    /// Put a symlink to the emulated servo's terminal here.
    pub servo_link: Option<PathBuf>,
    /// Emulated servo ID.
    pub servo_id: u8,
    /// Tests of the runtime, each in simulated seconds after offboard engaged: the pilot
    /// switches to position mode.
    pub leave_offboard_at: Option<f64>,
    /// The IMU stream stops.
    pub imu_stop_at: Option<f64>,
    /// The motion-capture stream stops.
    pub mocap_stop_at: Option<f64>,
    /// For 0.2 s, IMU samples and poses with NaN values and messages that do not decode as
    /// their type.
    pub garbage_at: Option<f64>,
    /// Give up when no offboard stream has engaged after this much real time, s.
    pub wait_timeout: f64,
    /// Lockstep, as PX4's SITL with its simulators: once the runtime answers the IMU samples,
    /// the step after each sample waits (at most [`LOCKSTEP_WAIT_S`] of real time) for the
    /// `actuator_motors` of that sample's control period (before offboard, when the runtime sends
    /// only the heartbeat: for the heartbeat of that sample), so a loaded machine slows the
    /// simulation rather than delaying the control in simulated time. The command then acts one
    /// physics step (`sim.dt`) after its sample. Off: the stand-in runs on the wall clock and the
    /// runtime's real latency, times `speed`, is the vehicle's.
    pub lockstep: bool,
}

/// Longest real-time wait of a lockstep step for its command, s; after one that times out, the
/// stand-in runs free until a command answers the newest sample again.
pub const LOCKSTEP_WAIT_S: f64 = 0.25;

/// What the stand-in observed besides the flight's judgement.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct VehicleReport {
    /// Simulated time offboard was engaged, s.
    pub offboard_engaged_s: Option<f64>,
    /// Simulated time offboard ended, s.
    pub offboard_ended_s: Option<f64>,
    /// Why offboard ended: `failsafe_offboard_loss`, `pilot`, `mission_end`.
    pub offboard_end: Option<String>,
    /// `actuator_motors` received.
    pub actuator_messages: u64,
    /// `actuator_motors` entries (of the six motors) that were NaN or outside [0, 1].
    pub invalid_motor_entries: u64,
    /// `offboard_control_mode` received.
    pub heartbeats: u64,
    /// Smallest and largest `actuator_motors` entry applied.
    pub control_min: f32,
    /// Largest.
    pub control_max: f32,
    /// The runtime's end event (`completed`, `aborted`, `stopped`) and its reason.
    pub runtime_end: Option<(String, String)>,
    /// Servo torque enabled at the end (must be false).
    pub servo_torque_on_at_end: bool,
    /// Screwing ever started on the servo (torque on in Current-based Position Control).
    pub servo_turned: bool,
    /// Lockstep waits that ran out before the command came (0 unless the runtime stopped
    /// answering, or refused a sample).
    pub lockstep_timeouts: u64,
}

/// The stand-in's result.
#[derive(Clone, Debug)]
pub struct VehicleResult {
    /// Judged from the truth, fields of `fly --json`.
    pub flight: FlightResult,
    /// The rest.
    pub report: VehicleReport,
}

// Each message keeps its arrival instant; only the heartbeat's is used.
#[allow(dead_code)]
enum Ev {
    Heartbeat(Result<OffboardControlMode, String>, Instant),
    Motors(Result<ActuatorMotors, String>, Instant),
    Mission(Result<MissionEvent, String>, Instant),
}

/// A message of the same type name but not its layout, to test decoding failures.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct Garbage {
    junk: u8,
}
impl ros2_client::Message for Garbage {}

fn us(t: f64) -> u64 {
    BOOT_US + (t.max(0.0) * 1e6).round() as u64
}

/// Keeps the distinct state and reason names of the events as `&'static str`: there are a
/// dozen, each leaked once.
#[derive(Default)]
struct Names(HashSet<&'static str>);

impl Names {
    fn get(&mut self, s: &str) -> &'static str {
        if let Some(n) = self.0.get(s) {
            return n;
        }
        // A peer sending names of its own must not grow the memory without bound.
        if self.0.len() >= 64 {
            return "unknown";
        }
        let n: &'static str = Box::leak(s.to_string().into_boxed_str());
        self.0.insert(n);
        n
    }
}

fn state_of(s: &str) -> Option<MissionState> {
    MissionState::ALL.into_iter().find(|m| m.as_str() == s)
}

/// Stand-in for PX4's position controller: hold a pose on the truth.
struct Hold {
    ctrl: PoseController,
    alloc: Allocator,
    target: Vec3,
    mass: f64,
    inertia: Mat3,
}

impl Hold {
    fn step(&mut self, dt: f64, w: &World) -> [f64; 6] {
        let b = &w.body;
        let est = PoseEstimate {
            p_wb: b.p,
            v_wb: b.v,
            r_wb: b.rotation(),
            omega_b: b.omega,
        };
        let sp = PoseSetpoint {
            p_wb: self.target,
            v_wb: Vec3::zeros(),
            r_wb: Mat3::identity(),
        };
        let o = self.ctrl.step(
            dt,
            &est,
            &sp,
            self.mass,
            &self.inertia,
            &Vec3::zeros(),
            [false; 3],
        );
        let f_b = est.r_wb.transpose() * o.f_w;
        let wrench = Vector6::new(f_b.x, f_b.y, f_b.z, o.tau_b.x, o.tau_b.y, o.tau_b.z);
        self.alloc.allocate(&wrench).speeds
    }
}

/// Fly the stand-in until the flight ends; `signal` (SIGINT/SIGTERM) ends it early.
pub fn run(vc: &VehicleConfig, signal: &AtomicUsize) -> Result<VehicleResult, DdsError> {
    let spec = &vc.spec;
    let cfg = &spec.config;
    let hole = spec.hole.unwrap_or_else(|| drawn_hole(cfg, spec.seed));
    let expected = cfg.mission.expected_hole;
    let mut world = World::new(cfg, spec.seed, hole, spec.start.unwrap_or(expected));
    // Every physics step hands over what the sensors delivered in it, at its delivery time.
    world.substeps = 1;
    world.control_on_imu = false;
    let geometry = cfg.vehicle.rotors;
    let max_steps = (cfg.sim.time_limit_s / world.dt).ceil() as u64;
    let control_dt = 1.0 / cfg.onboard.rate_hz.0;
    let hold_every = ((control_dt / world.dt).round() as u64).max(1);
    let mut hold = Hold {
        ctrl: PoseController::new(cfg.control),
        alloc: Allocator::new(geometry)
            .ok_or_else(|| DdsError("the rotor geometry cannot be allocated".into()))?,
        target: world.body.p,
        mass: cfg.vehicle.mass,
        inertia: diag3(cfg.vehicle.inertia),
    };

    let mut dds = Dds::new(vc.domain_id, "px4_stand_in")?;
    let be = qos_best_effort();
    let imu_pub = dds.publisher::<SensorCombined>(
        topics::SENSOR_COMBINED,
        "px4_msgs/msg/SensorCombined",
        be.clone(),
    )?;
    let status_pub = dds.publisher::<VehicleStatus>(
        &msgs::versioned(topics::VEHICLE_STATUS, VehicleStatus::MESSAGE_VERSION),
        "px4_msgs/msg/VehicleStatus",
        be.clone(),
    )?;
    let mode_pub = dds.publisher::<VehicleControlMode>(
        topics::VEHICLE_CONTROL_MODE,
        "px4_msgs/msg/VehicleControlMode",
        be.clone(),
    )?;
    // vrpn_mocap publishes with the default (reliable) QoS.
    let pose_pub = dds.publisher::<PoseStamped>(
        &vc.mocap_topic,
        "geometry_msgs/msg/PoseStamped",
        qos_reliable(1),
    )?;
    let bad_imu_pub = dds.publisher::<Garbage>(
        topics::SENSOR_COMBINED,
        "px4_msgs/msg/SensorCombined",
        be.clone(),
    )?;
    let (tx, rx) = mpsc::channel::<Ev>();
    let hb_sub = dds.subscription::<OffboardControlMode>(
        topics::OFFBOARD_CONTROL_MODE,
        "px4_msgs/msg/OffboardControlMode",
        be.clone(),
    )?;
    let mot_sub = dds.subscription::<ActuatorMotors>(
        topics::ACTUATOR_MOTORS,
        "px4_msgs/msg/ActuatorMotors",
        be,
    )?;
    let ev_sub = dds.subscription::<MissionEvent>(
        topics::MISSION_EVENTS,
        "aeroscrew_msgs/msg/MissionEvent",
        qos_reliable(100),
    )?;
    spawn_reader("heartbeat", hb_sub, tx.clone(), Ev::Heartbeat);
    spawn_reader("motors", mot_sub, tx.clone(), Ev::Motors);
    spawn_reader("events", ev_sub, tx, Ev::Mission);

    let emulator = match &vc.servo_link {
        Some(l) => Some(
            Emulator::start(ControlTable::new(vc.servo_id), Some(l))
                .map_err(|e| DdsError(format!("servo emulator at `{}`: {e}", l.display())))?,
        ),
        None => None,
    };
    let mocap_epoch = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0);

    let mut judge = Judge::new();
    let mut names = Names::default();
    let mut report = VehicleReport {
        control_min: f32::INFINITY,
        control_max: f32::NEG_INFINITY,
        ..VehicleReport::default()
    };
    let mut nav = VehicleStatus::NAVIGATION_STATE_POSCTL;
    let mut failsafe = false;
    let mut stream_start: Option<f64> = None;
    let mut last_hb: Option<f64> = None;
    let mut latest: Option<ActuatorMotors> = None;
    let mut end_event_at: Option<f64> = None;
    let mut mission_end: Option<(String, String)> = None;
    let mut rotor_cmd = world.rotors.speeds;
    let mut servo_cmd = ServoCommand::default();
    let mut last_status_t = f64::NEG_INFINITY;
    let mut status_dirty = true;
    let mut crash: Option<String> = None;
    let mut ended_for: Option<&'static str> = None;
    // Lockstep: the stamp of the IMU sample whose command the next step waits for, the newest
    // stamp sent, whether the runtime is answering, and what arrived during a wait.
    let mut await_stamp: Option<u64> = None;
    let mut last_imu_stamp: Option<u64> = None;
    let mut lockstep_live = false;
    let mut early: Vec<Ev> = Vec::new();
    let start = Instant::now();
    // Simulated time t is due at origin + t / speed. In lockstep the origin moves on by every
    // wait and every lag, so the stand-in never bursts ahead to catch up with the wall clock
    // (a burst would overwrite the runtime's keep-last-1 IMU samples).
    let mut origin = start;
    let mut t = 0.0;

    while world.step < max_steps {
        t = world.t();
        if signal.load(Ordering::Relaxed) != 0 {
            ended_for.get_or_insert("signal");
            break;
        }
        let due = origin + Duration::from_secs_f64(t / vc.speed);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        } else if vc.lockstep {
            origin += now - due;
        }
        if let Some(stamp) = await_stamp.take()
            && lockstep_live
        {
            let waited = Instant::now();
            let deadline = waited + Duration::from_secs_f64(LOCKSTEP_WAIT_S);
            loop {
                match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                    Ok(ev) => {
                        // Before offboard the runtime answers with the heartbeat alone.
                        let answered = matches!(
                            &ev,
                            Ev::Motors(Ok(m), _) if m.timestamp_sample >= stamp
                        ) || matches!(
                            &ev,
                            Ev::Heartbeat(Ok(m), _) if m.timestamp >= stamp
                        );
                        early.push(ev);
                        if answered {
                            break;
                        }
                    }
                    Err(_) => {
                        lockstep_live = false;
                        report.lockstep_timeouts += 1;
                        break;
                    }
                }
            }
            origin += waited.elapsed();
        }
        let sim_of = |i: Instant| i.saturating_duration_since(origin).as_secs_f64() * vc.speed;
        let mut early_events = std::mem::take(&mut early).into_iter();
        while let Some(ev) = early_events.next().or_else(|| rx.try_recv().ok()) {
            match ev {
                Ev::Heartbeat(Ok(m), at) if m.direct_actuator => {
                    if vc.lockstep && last_imu_stamp == Some(m.timestamp) {
                        lockstep_live = true;
                    }
                    let ts = sim_of(at).min(t);
                    report.heartbeats += 1;
                    if last_hb.is_none_or(|h| ts - h > STREAM_GAP_S) {
                        stream_start = Some(ts);
                    }
                    last_hb = Some(ts);
                }
                Ev::Heartbeat(..) => {}
                Ev::Motors(Ok(m), _) => {
                    report.actuator_messages += 1;
                    if vc.lockstep && last_imu_stamp == Some(m.timestamp_sample) {
                        lockstep_live = true;
                    }
                    latest = Some(m);
                }
                Ev::Motors(Err(_), _) => {}
                Ev::Mission(Ok(e), _) => {
                    if !e.to.is_empty() {
                        if let (Some(from), Some(to)) = (state_of(&e.from), state_of(&e.to)) {
                            judge.on_transition(from, to, names.get(&e.reason), t, &world, cfg);
                        }
                    } else if !e.end.is_empty() && mission_end.is_none() {
                        mission_end = Some((e.end.clone(), e.reason.clone()));
                        // The pilot takes over after the mission's own end; after the runtime
                        // stopped streaming ("stopped") PX4's offboard-loss failsafe does.
                        if e.end != "stopped" {
                            end_event_at = Some(t);
                        }
                    }
                    if !e.end.is_empty() {
                        report.runtime_end = Some((e.end, e.reason));
                    }
                }
                Ev::Mission(Err(_), _) => {}
            }
        }
        // Test events count from offboard's engagement, whenever the runtime got there.
        let engaged = report.offboard_engaged_s;
        let after = |x: f64| engaged.is_some_and(|e| t - e >= x);
        // PX4's mode logic, and the pilot's.
        let offboard = nav == VehicleStatus::NAVIGATION_STATE_OFFBOARD;
        let streaming = last_hb.is_some_and(|h| t - h <= STREAM_GAP_S);
        if !offboard
            && report.offboard_engaged_s.is_none()
            && streaming
            && stream_start.is_some_and(|s| t - s >= STREAM_BEFORE_OFFBOARD_S)
        {
            nav = VehicleStatus::NAVIGATION_STATE_OFFBOARD;
            report.offboard_engaged_s = Some(t);
            status_dirty = true;
        }
        if offboard {
            let why = if last_hb.is_some_and(|h| t - h > OFFBOARD_LOSS_S) {
                failsafe = true;
                Some("failsafe_offboard_loss")
            } else if vc.leave_offboard_at.is_some_and(&after) {
                Some("pilot")
            } else if end_event_at.is_some_and(|e| t - e >= 1.0) {
                Some("mission_end")
            } else {
                None
            };
            if let Some(w) = why {
                nav = VehicleStatus::NAVIGATION_STATE_POSCTL;
                report.offboard_ended_s = Some(t);
                report.offboard_end = Some(w.into());
                hold.target = world.body.p;
                hold.ctrl.reset();
                status_dirty = true;
            }
        }
        if report.offboard_ended_s.is_some_and(|e| t - e >= 2.0) {
            break;
        }
        if report.offboard_engaged_s.is_none() && start.elapsed().as_secs_f64() > vc.wait_timeout {
            ended_for = Some("no_offboard_stream");
            break;
        }
        // Rotor commands: actuator_motors in offboard, the hold otherwise.
        if nav == VehicleStatus::NAVIGATION_STATE_OFFBOARD {
            if let Some(m) = latest.take() {
                for (k, &r) in MOTOR_ROTOR.iter().enumerate() {
                    let u = m.control[k];
                    if u.is_finite() && (0.0..=1.0).contains(&u) {
                        report.control_min = report.control_min.min(u);
                        report.control_max = report.control_max.max(u);
                        rotor_cmd[r] = geometry.speed_max * (u as f64).sqrt();
                    } else {
                        // PX4: NaN stops the motor; out of range is clipped.
                        report.invalid_motor_entries += 1;
                        rotor_cmd[r] = if u.is_nan() {
                            0.0
                        } else {
                            geometry.speed_max * (u.clamp(0.0, 1.0) as f64).sqrt()
                        };
                    }
                }
            }
        } else if world.step.is_multiple_of(hold_every) {
            rotor_cmd = hold.step(control_dt, &world);
        }
        if let Some(e) = &emulator {
            let tab = e.table.lock().unwrap_or_else(|p| p.into_inner());
            servo_cmd = tab.servo_command(world.servo.theta);
            report.servo_turned |= servo_cmd.enabled;
        }
        // Sensors, as delivered in this step.
        if let Some(inp) = world.sense() {
            let garbage = vc.garbage_at.is_some_and(|g| after(g) && !after(g + 0.2));
            if let Some(imu) = inp.imu
                && !vc.imu_stop_at.is_some_and(after)
            {
                let (a, g) = if garbage {
                    let _ = bad_imu_pub.publish(Garbage { junk: 7 });
                    ([f32::NAN; 3], [0.0, f32::INFINITY, 0.0])
                } else {
                    (
                        frames::b_to_frd(&imu.accel_b),
                        frames::b_to_frd(&imu.gyro_b),
                    )
                };
                let dt_us = (1e6 / cfg.imu.rate_hz).round() as u32;
                await_stamp = Some(us(imu.t));
                last_imu_stamp = await_stamp;
                let _ = imu_pub.publish(SensorCombined {
                    timestamp: us(imu.t),
                    gyro_rad: g,
                    gyro_integral_dt: dt_us,
                    accelerometer_timestamp_relative: 0,
                    accelerometer_m_s2: a,
                    accelerometer_integral_dt: dt_us,
                    ..SensorCombined::default()
                });
            }
            if let Some(m) = inp.mocap
                && !vc.mocap_stop_at.is_some_and(after)
            {
                let (p, q) = vc.mocap_frame.w_to_pose(&m.p_wb, &m.q_wb);
                let (p, q) = if garbage {
                    ([f64::NAN, 0.0, 0.0], [0.0; 4])
                } else {
                    (p, q)
                };
                let _ = pose_pub.publish(mocap_pose(p, q, mocap_epoch + m.t_capture));
            }
            if let Some(e) = &emulator {
                e.table
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .set_present(&inp.servo, world.servo.omega);
            }
        }
        if status_dirty || t - last_status_t >= 0.2 {
            status_dirty = false;
            last_status_t = t;
            let _ = status_pub.publish(VehicleStatus {
                timestamp: us(t),
                armed_time: us(0.0),
                arming_state: VehicleStatus::ARMING_STATE_ARMED,
                nav_state_timestamp: us(t),
                nav_state_user_intention: nav,
                nav_state: nav,
                vehicle_type: VehicleStatus::VEHICLE_TYPE_ROTARY_WING,
                failsafe,
                system_type: 13,
                system_id: 1,
                component_id: 1,
                safety_off: true,
                power_input_valid: true,
                pre_flight_checks_pass: true,
                ..VehicleStatus::default()
            });
            // Commander publishes its control flags with every vehicle_status.
            let offboard = nav == VehicleStatus::NAVIGATION_STATE_OFFBOARD;
            let _ = mode_pub.publish(VehicleControlMode {
                timestamp: us(t),
                flag_armed: true,
                flag_multicopter_position_control_enabled: !offboard,
                flag_control_offboard_enabled: offboard,
                flag_control_position_enabled: !offboard,
                flag_control_velocity_enabled: !offboard,
                flag_control_altitude_enabled: !offboard,
                flag_control_climb_rate_enabled: !offboard,
                flag_control_attitude_enabled: !offboard,
                flag_control_rates_enabled: !offboard,
                flag_control_allocation_enabled: !offboard,
                flag_control_manual_enabled: !offboard,
                source_id: nav,
                ..VehicleControlMode::default()
            });
        }
        let contact = world.physics(&rotor_cmd, &servo_cmd);
        judge.on_physics_step(t, &contact, &world, cfg);
        if let Some(c) = world.crash(cfg) {
            crash = Some(c);
            break;
        }
    }
    report.servo_torque_on_at_end = servo_torque_on(emulator.as_ref());
    let r = verdict(
        judge,
        &world,
        cfg,
        t,
        spec.seed,
        (hole, expected),
        mission_end.as_ref(),
        report.offboard_end.as_deref(),
        ended_for.map(String::from),
        crash,
    );
    drop(emulator);
    Ok(VehicleResult { flight: r, report })
}

/// The motion capture's message for a pose in its own frame (`MocapFrame::w_to_pose`), stamped
/// with its capture time, s since the epoch.
pub(crate) fn mocap_pose(p: [f64; 3], q: [f64; 4], stamp_s: f64) -> PoseStamped {
    PoseStamped {
        header: Header {
            stamp: Time::from_secs(stamp_s),
            frame_id: "world".into(),
        },
        pose: Pose {
            position: Point {
                x: p[0],
                y: p[1],
                z: p[2],
            },
            orientation: Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            },
        },
    }
}

/// Whether the emulated servo's torque is still on (true when its table cannot be read): a flight must end with it
/// off.
pub(crate) fn servo_torque_on(emulator: Option<&Emulator>) -> bool {
    emulator.is_some_and(|e| {
        e.table
            .lock()
            .map(|t| t.get(crate::dynamixel::reg::TORQUE_ENABLE, 1) == 1)
            .unwrap_or(true)
    })
}

/// The stand-in vehicle's verdict (shared by [`run`] and the SITL engine): the judge's result from the truth, with
/// the runtime's own end put in its place when the vehicle did not crash: an abort the runtime reported (and its
/// reason), offboard ending before the mission, or why the vehicle stopped (`ended_for`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn verdict(
    judge: Judge,
    world: &World,
    cfg: &aeroscrew_sim::SimConfig,
    t: f64,
    seed: u64,
    (hole, expected): ([f64; 2], [f64; 2]),
    mission_end: Option<&(String, String)>,
    offboard_end: Option<&str>,
    ended_for: Option<String>,
    crash: Option<String>,
) -> FlightResult {
    let end = match mission_end.map(|(e, _)| e.as_str()) {
        Some("completed") => Some(MissionEnd::Completed),
        // The reason is the runtime's, restored below; the outcome is all `Aborted` decides.
        Some(_) => Some(MissionEnd::Aborted(Reason::SearchTimeout)),
        None => None,
    };
    let crashed = crash.is_some();
    let mut r = judge.result(world, cfg, t, end, crash);
    r.seed = seed;
    r.hole_offset_m = [hole[0] - expected[0], hole[1] - expected[1]];
    r.hole_m = hole;
    r.expected_m = expected;
    if !crashed {
        let why = match (mission_end, offboard_end, ended_for) {
            (Some((e, why)), _, _) if e != "completed" => Some(why.clone()),
            (None, Some(w), _) => Some(format!("offboard ended before the mission: {w}")),
            (None, None, Some(why)) => Some(why),
            _ => None,
        };
        if let Some(why) = why {
            r.outcome = Outcome::Aborted;
            r.reason = Some(why);
        }
    }
    r
}
