//! `aeroscrew vehicle --sitl`: the simulator as PX4 SITL's physics engine, as Gazebo and
//! jMAVSim are, over MAVLink HIL (PX4's `simulator_mavlink`, airframe 10016 or any that starts
//! it), with a test pilot on PX4's MAVLink API link.
//!
//! PX4 is the TCP client of the simulator (`simulator_mavlink start -c 4560`): this listens on
//! `listen` and, once PX4 has connected, steps the world of `fly` (same seed, hole, config,
//! faults, model error) at its physics rate in real time (or `speed` times faster) and sends:
//! - `HIL_SENSOR` at each IMU sample: the simulated IMU (noise, bias, misalignment of the
//!   world's IMU) in PX4's body frame FRD (m/s^2, rad/s), a constant earth field rotated into
//!   FRD (gauss), and the barometer of the vehicle's height (hPa, ISA at `BARO_HOME_ALT_M`).
//!   PX4's clock is the simulated time ([`crate::vehicle::BOOT_US`] + t).
//! - no `HIL_GPS`: indoors, EKF2 runs on the motion capture (`EKF2_GPS_CTRL 0`).
//!
//! and takes `HIL_ACTUATOR_CONTROLS` back: output channel `i` (0-based) is `PWM_MAIN_FUNC<i+1>`;
//! the vehicle is wired as the README's setup says, output `i` to PX4 motor `i + 1`, which is
//! onboard rotor [`MOTOR_ROTOR`]`[i]`, its speed `controls[i] * speed_max` (with `THR_MDL_FAC 1`
//! PX4 sends the square root of the normalised thrust). A parameter file with another motor order
//! or geometry therefore flies this vehicle wrongly, as it would a real one.
//!
//! Lockstep: PX4 SITL's clock runs on `HIL_SENSOR` time stamps. While PX4's own control
//! allocator runs (any mode but offboard with direct actuators) it answers every sample with
//! `HIL_ACTUATOR_CONTROLS` of that time, and the physics step of a sample waits for it (at most
//! [`LOCKSTEP_WAIT_S`] of real time), as Gazebo's lockstep does. In offboard the motors follow `actuator_motors` from
//! `aeroscrew px4`, which PX4 takes from DDS whenever its client next wakes; the step then waits
//! (at most as long) until the runtime has answered every `sensor_combined` PX4 forwarded up to
//! [`RUNTIME_LAG_S`] of simulated time ago (both read here from DDS; their stamps are PX4's clock
//! with `UXRCE_DDS_SYNCT 0`), so a loaded machine slows the simulation rather than delaying
//! the control. A wait that runs out (the runtime stopped: PX4's offboard-loss failsafe is
//! about to act) lets the simulation run free until the runtime answers again.
//!
//! The vehicle starts on a pad `pad_drop` below the mission's home pose (held still until the
//! rotors lift it). The pilot (a ground station on PX4's API link, MAVLink 2, streaming centred
//! sticks as `MANUAL_CONTROL` like a joystick the pilot does not touch): position mode, arm,
//! throttle up to the home height, a steady hover, offboard; after the mission's end event (or
//! an offboard loss: PX4's failsafe acts on its own) the flight goes on `after_offboard_s` and is
//! judged from the truth as `fly` judges it. Motion capture goes out as `vrpn_mocap` would
//! (`geometry_msgs/PoseStamped`); the screwdriver is the emulated Dynamixel of
//! [`crate::vehicle`].

use crate::dds::{Dds, DdsError, qos_best_effort, qos_reliable, spawn_reader};
use crate::dxl_emulator::{ControlTable, Emulator};
use crate::frames;
use crate::motors::MOTOR_ROTOR;
use crate::msgs::{
    self, ActuatorMotors, MissionEvent, PoseStamped, SensorCombined, VehicleControlMode,
    VehicleLocalPosition, VehicleStatus, topics,
};
use crate::vehicle::{BOOT_US, VehicleConfig, mocap_pose, servo_torque_on, verdict};
use aeroscrew_onboard::math::{Quat, Vec3};
use aeroscrew_onboard::{MissionState, ServoCommand};
use aeroscrew_sim::FlightResult;
use aeroscrew_sim::flight::{Judge, drawn_hole};
use aeroscrew_sim::world::World;
use mavlink::dialects::common::{self as mav, MavMessage};
use mavlink::{MavConnection, MavHeader};
use std::collections::VecDeque;
use std::net::TcpListener;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

/// Longest real-time wait of a lockstep step, s.
pub const LOCKSTEP_WAIT_S: f64 = 0.25;
/// In offboard, the runtime's commands may lag the simulation by this much simulated time
/// before a step waits for them, s: 0, each forwarded sample's command is in PX4's hands before
/// the simulation goes on (PX4 applies it when its DDS client next wakes, at the latest with the
/// next `HIL_SENSOR`).
pub const RUNTIME_LAG_S: f64 = 0.0;
/// In offboard, PX4's newest forwarded `sensor_combined` may lag the simulation by this much
/// before a step waits for PX4 (it forwards one every 8 or 12 ms of its time, now and then 16),
/// us.
const PX4_LAG_US: u64 = 20_000;
/// Height of the place the barometer's pressure is computed for, m above sea level.
pub const BARO_HOME_ALT_M: f64 = 488.0;
/// The earth's field in NED, gauss (mid-latitude Europe: 0.21 north, 0.43 down).
pub const MAG_NED_GAUSS: [f64; 3] = [0.21, 0.0, 0.43];
/// Magnetometer noise (1 sigma per axis), gauss: PX4 flags a sensor whose readings never change
/// as stale.
pub const MAG_NOISE_GAUSS: f64 = 0.002;
/// Barometer noise (1 sigma), m of height.
pub const BARO_NOISE_M: f64 = 0.02;

/// Gaussian noise of the sensors PX4 reads beyond the world's IMU (its own stream).
struct Noise(rand_chacha::ChaCha8Rng);

impl Noise {
    fn vec(&mut self, sigma: f64) -> Vec3 {
        use rand::Rng;
        let mut g = || -> f64 { self.0.sample(rand_distr::StandardNormal) };
        Vec3::new(g(), g(), g()) * sigma
    }
}

/// PX4's custom main modes (`px4_custom_mode.h`).
const PX4_MAIN_POSCTL: u32 = 3;
const PX4_MAIN_OFFBOARD: u32 = 6;
/// PX4's nav state offboard (`vehicle_status.nav_state`).
const NAV_STATE_OFFBOARD: u8 = 14;

/// Settings of the SITL physics engine.
#[derive(Clone, Debug)]
pub struct SitlConfig {
    /// The flight and its DDS, motion-capture and servo settings (as `aeroscrew vehicle`).
    pub vehicle: VehicleConfig,
    /// Where PX4's `simulator_mavlink` connects, e.g. `127.0.0.1:4560`.
    pub listen: String,
    /// PX4's MAVLink API link the pilot talks to (`14580 + instance` in PX4 SITL).
    pub pilot_link: String,
    /// The pad below the home pose, m.
    pub pad_drop: f64,
    /// Simulated time the flight goes on after offboard ended, s.
    pub after_offboard_s: f64,
    /// Simulated seconds of steady hover at the home height before the pilot switches to
    /// offboard.
    pub hover_before_offboard_s: f64,
    /// The pilot switches to position mode this many simulated seconds after offboard engaged
    /// (`None`: only after the mission's end).
    pub leave_offboard_after_s: Option<f64>,
    /// Also be the motion-capture bridge to PX4: publish each pose on
    /// `/fmu/in/vehicle_visual_odometry` for EKF2 (as a separate mocap node would), so that EKF2
    /// keeps its external vision when the runtime (which sends the same) stops.
    pub mocap_to_px4: bool,
}

/// PX4's estimate against the truth.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct EkfReport {
    /// `vehicle_local_position` samples compared (from the first valid one on).
    pub samples: u64,
    /// Samples with `xy_valid` and `z_valid` false, after the first valid one.
    pub invalid: u64,
    /// Largest distance of EKF2's position from the truth (the marker frame's origin in PX4's
    /// local frame at the sample's time), m, over the samples while offboard.
    pub max_error_offboard_m: Option<f64>,
    /// Its RMS while offboard, m.
    pub rms_error_offboard_m: Option<f64>,
    /// Largest distance over all valid samples, m.
    pub max_error_m: Option<f64>,
}

/// The hold after an offboard loss: PX4's own controller flying.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct HoldReport {
    /// Simulated time offboard ended by PX4's failsafe, s.
    pub from_s: f64,
    /// How long the flight went on after it, s.
    pub duration_s: f64,
    /// Largest distance of the body from where it was when offboard ended, m.
    pub max_deviation_m: f64,
}

/// The flight after the runtime's last command, when PX4's own failsafe ended offboard (the
/// runtime stopped answering: killed, crashed, hung): PX4's mixer flies its last
/// `actuator_motors` until `COM_OF_LOSS_T` runs out, then PX4's own controller flies the mode
/// `COM_OBL_RC_ACT` gives. Judged from the truth; distances are the body's from where it was at
/// the last command.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RuntimeLossReport {
    /// Simulated time the engine received the runtime's last `actuator_motors`, s.
    pub last_command_s: f64,
    /// From it to PX4's first nav state other than offboard (`vehicle_status`'s
    /// `nav_state_timestamp`, PX4's clock), s.
    pub offboard_ended_after_s: Option<f64>,
    /// How long the flight went on after the last command, s.
    pub duration_s: f64,
    /// Largest distance, m.
    pub max_deviation_m: f64,
    /// The distance when PX4 left offboard (on the frozen last command until then), m.
    pub deviation_at_offboard_end_m: Option<f64>,
    /// Largest distance after PX4 left offboard (its own controller flying), m.
    pub max_deviation_after_offboard_m: Option<f64>,
    /// The distance at the end of the flight, m.
    pub end_deviation_m: f64,
    /// Largest tilt of the body's z axis from the vertical after the last command, deg.
    pub max_tilt_deg: f64,
    /// From the last command to the first physics step without a normal force on the tip (the
    /// tip off the wall), s.
    pub contact_released_after_s: Option<f64>,
    /// PX4's changes of nav state (`vehicle_status.nav_state`) stamped after the last command,
    /// in order: 2 position mode, 4 hold (auto loiter), 15 stabilized, 1 altitude mode.
    pub px4_nav_states: Vec<u8>,
    /// Every 0.5 s of simulated time from the last command: the time since it (s), the body's
    /// displacement from where it was (m, W: x out of the wall, z up) and the tip's normal
    /// force on the wall (N).
    pub track: Vec<[f64; 5]>,
}

/// The runtime's commands against what PX4's mixer sent back (in offboard).
///
/// Judged after the flight by PX4's own clock (lockstep, `UXRCE_DDS_SYNCT 0`), not by the order
/// in which the two streams reach the engine: a `HIL_ACTUATOR_CONTROLS` (TCP, straight from PX4)
/// can arrive before the `actuator_motors` it carries (DDS, through the Agent) or before the
/// `vehicle_control_mode` that says offboard began or ended, and on a loaded machine by tens of
/// milliseconds (seen: 1-9 of about 490 outputs unmatched when judged on arrival, with two `yes`
/// processes beside the flight).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct CommandReport {
    /// `actuator_motors` of the runtime seen on DDS.
    pub runtime_commands: u64,
    /// `HIL_ACTUATOR_CONTROLS` of offboard: stamped strictly after the `vehicle_control_mode`
    /// that switched PX4's control allocator off and strictly before the one that switched it
    /// back on. The output stamped with the switch's own time is PX4's step of the switch, its
    /// allocator's last (seen: equal to the allocator's output before it to 0.001, with no
    /// command of the runtime yet).
    pub hil_controls_offboard: u64,
    /// Of those, the ones equal (to 1e-3) to the square root of one of the runtime's 64 newest
    /// commands for samples up to the output's PX4 time, output `i` = `actuator_motors.control[i]`
    /// (PX4's thrust model and the parameter file's output functions applied).
    pub matched: u64,
    /// The ones equal to no such command in that order.
    pub unmatched: u64,
    /// Of the runtime's commands for samples before the last offboard output, those no output
    /// carried (superseded before PX4 applied them).
    pub never_applied: u64,
    /// Simulated time from a command's IMU sample to the physics step that first flies it, ms:
    /// median, 99th percentile, largest.
    pub lag_ms: Option<[f64; 3]>,
    /// PX4's clock from a command's IMU sample to the `HIL_ACTUATOR_CONTROLS` that first carries
    /// it (the time PX4's DDS client took it from the Agent and its mixer sent it), ms: median,
    /// 99th percentile, largest.
    pub px4_lag_ms: Option<[f64; 3]>,
    /// Simulated time between the `sensor_combined` samples PX4 forwarded, ms: median, 99th
    /// percentile, largest (offboard).
    pub forwarded_interval_ms: Option<[f64; 3]>,
    /// The first [`UNMATCHED_KEPT`] unmatched outputs, with what PX4 and the runtime were doing.
    pub unmatched_outputs: Vec<UnmatchedOutput>,
}

/// How many unmatched outputs [`CommandReport::unmatched_outputs`] keeps.
pub const UNMATCHED_KEPT: usize = 20;
/// Commands to compare an output with: the runtime's newest for samples up to its time.
const COMMANDS_COMPARED: usize = 64;
/// Outputs and commands kept for the comparison (an hour of offboard at 250 Hz).
const MAX_OUTPUTS_KEPT: usize = 900_000;

/// One `HIL_ACTUATOR_CONTROLS` as the engine received it.
#[derive(Clone, Copy, Debug)]
pub struct HilOutput {
    /// PX4's time stamp (`time_usec`), us.
    pub px4_us: u64,
    /// The simulated time it arrived (PX4's clock of the engine's step), us.
    pub sim_us: u64,
    /// Outputs 1-6.
    pub controls: [f32; 6],
}

/// One of the runtime's `actuator_motors` as PX4 should output it.
#[derive(Clone, Copy, Debug)]
pub struct RuntimeCommand {
    /// Its IMU sample's PX4 time (`timestamp_sample`), us.
    pub sample_us: u64,
    /// Outputs 1-6 for it: the square root of `control[i]` (`THR_MDL_FAC 1`).
    pub outputs: [f32; 6],
}

/// An offboard `HIL_ACTUATOR_CONTROLS` equal to none of the runtime's commands.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct UnmatchedOutput {
    /// Simulated time it arrived, s.
    pub t_s: f64,
    /// Its PX4 time (`time_usec`), us.
    pub px4_time_us: u64,
    /// The outputs 1-6.
    pub controls: [f32; 6],
    /// The nearest of the commands it was compared with: its sample's PX4 time (us), the
    /// outputs, the largest difference.
    pub nearest: Option<(u64, [f32; 6], f32)>,
    /// The runtime's commands for samples up to its time.
    pub runtime_commands_before: u64,
    /// Largest difference from PX4's last output before offboard (its allocator's).
    pub diff_from_last_allocator_output: Option<f32>,
    /// The last change of `vehicle_control_mode` up to its time: PX4 time (us) and
    /// `flag_control_allocation_enabled`.
    pub control_mode: Option<(u64, bool)>,
    /// PX4's nav state up to its time (`vehicle_status`: `nav_state_timestamp`, `nav_state`).
    pub nav_state: Option<(u64, u8)>,
}

/// Whether PX4 was in offboard for the whole step of an output stamped `px4_us`: the last change
/// of `flag_control_allocation_enabled` (`modes`, by PX4 time, allocator on before the first)
/// strictly before it switched the allocator off, and no change is stamped with its own time.
fn offboard_at(modes: &[(u64, bool)], px4_us: u64) -> bool {
    let i = modes.partition_point(|m| m.0 < px4_us);
    i > 0 && !modes[i - 1].1 && modes.get(i).is_none_or(|m| m.0 > px4_us)
}

/// Compare every offboard output of PX4's mixer (`outputs`, in arrival order) with the
/// runtime's `commands` by PX4 time (see [`CommandReport`]); `modes` and `nav` are PX4's changes
/// of `flag_control_allocation_enabled` and of its nav state, by PX4 time. `runtime_commands`
/// and `forwarded_interval_ms` are left to the caller.
pub fn compare_commands(
    outputs: &[HilOutput],
    commands: &[RuntimeCommand],
    modes: &[(u64, bool)],
    nav: &[(u64, u8)],
) -> CommandReport {
    let mut cmds = commands.to_vec();
    cmds.sort_by_key(|c| c.sample_us);
    let mut applied = vec![false; cmds.len()];
    let diff = |a: &[f32; 6], b: &[f32; 6]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
    };
    let mut r = CommandReport::default();
    let (mut lags, mut px4_lags) = (Vec::new(), Vec::new());
    let mut last_allocator: Option<[f32; 6]> = None;
    let mut last_offboard_us = 0;
    for o in outputs {
        if !offboard_at(modes, o.px4_us) {
            last_allocator = Some(o.controls);
            continue;
        }
        r.hil_controls_offboard += 1;
        last_offboard_us = last_offboard_us.max(o.px4_us);
        let hi = cmds.partition_point(|c| c.sample_us <= o.px4_us);
        let lo = hi.saturating_sub(COMMANDS_COMPARED);
        let hit = (lo..hi)
            .rev()
            .find(|&k| diff(&cmds[k].outputs, &o.controls) < 1e-3);
        match hit {
            Some(k) => {
                r.matched += 1;
                if !applied[k] {
                    applied[k] = true;
                    let s = cmds[k].sample_us as f64;
                    lags.push((o.sim_us as f64 - s) * 1e-3);
                    px4_lags.push((o.px4_us as f64 - s) * 1e-3);
                }
            }
            None => {
                r.unmatched += 1;
                if r.unmatched_outputs.len() < UNMATCHED_KEPT {
                    let m = modes.partition_point(|m| m.0 <= o.px4_us);
                    let n = nav.partition_point(|n| n.0 <= o.px4_us);
                    r.unmatched_outputs.push(UnmatchedOutput {
                        t_s: o.sim_us.saturating_sub(crate::vehicle::BOOT_US) as f64 * 1e-6,
                        px4_time_us: o.px4_us,
                        controls: o.controls,
                        nearest: (lo..hi)
                            .map(|k| {
                                let c = &cmds[k];
                                (c.sample_us, c.outputs, diff(&c.outputs, &o.controls))
                            })
                            .min_by(|a, b| a.2.total_cmp(&b.2)),
                        runtime_commands_before: hi as u64,
                        diff_from_last_allocator_output: last_allocator
                            .as_ref()
                            .map(|a| diff(a, &o.controls)),
                        control_mode: m.checked_sub(1).map(|i| modes[i]),
                        nav_state: n.checked_sub(1).map(|i| nav[i]),
                    });
                }
            }
        }
    }
    r.never_applied = cmds
        .iter()
        .zip(&applied)
        .filter(|(c, a)| !**a && c.sample_us < last_offboard_us)
        .count() as u64;
    r.lag_ms = quantiles(&mut lags);
    r.px4_lag_ms = quantiles(&mut px4_lags);
    r
}

/// Median, 99th percentile and largest of `v` (sorted here).
fn quantiles(v: &mut [f64]) -> Option<[f64; 3]> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    Some([q(0.5), q(0.99), v[v.len() - 1]])
}

/// What the SITL engine observed besides the flight's judgement.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SitlReport {
    /// `HIL_SENSOR` sent.
    pub hil_sensor: u64,
    /// `HIL_ACTUATOR_CONTROLS` received.
    pub hil_actuator_controls: u64,
    /// Lockstep waits that ran out.
    pub lockstep_timeouts: u64,
    /// Simulated time PX4 reported armed, s.
    pub armed_s: Option<f64>,
    /// Simulated time the vehicle left the pad, s.
    pub airborne_s: Option<f64>,
    /// Simulated time PX4 entered offboard, s.
    pub offboard_engaged_s: Option<f64>,
    /// Simulated time PX4 left offboard, s.
    pub offboard_ended_s: Option<f64>,
    /// Why: `mission_end` (the pilot, 1 s after the mission's end), `pilot` (the pilot, at
    /// `--leave-offboard-at`), `px4` (PX4's own logic: the offboard-loss failsafe).
    pub offboard_end: Option<String>,
    /// PX4's main mode when the flight ended (`PX4_CUSTOM_MAIN_MODE`).
    pub px4_main_mode_at_end: Option<u32>,
    /// PX4 armed when the flight ended.
    pub px4_armed_at_end: bool,
    /// The runtime's end event and its reason.
    pub runtime_end: Option<(String, String)>,
    /// Servo torque enabled at the end (must be false).
    pub servo_torque_on_at_end: bool,
    /// Screwing ever started on the servo.
    pub servo_turned: bool,
    /// EKF2 against the truth.
    pub ekf: EkfReport,
    /// The runtime's commands through PX4.
    pub commands: CommandReport,
    /// After offboard ended, unless at the mission's end (PX4's own controller holding).
    pub hold: Option<HoldReport>,
    /// After the runtime's last command, when PX4's failsafe ended offboard (`offboard_end`
    /// `px4`).
    pub runtime_loss: Option<RuntimeLossReport>,
    /// PX4's STATUSTEXT messages of severity warning or worse (the first 50).
    pub px4_warnings: Vec<String>,
    /// The body's offset from the home pose when offboard engaged, m (W).
    pub offboard_engaged_offset_m: Option<[f64; 3]>,
    /// The body's offset from the home pose at the end, m (W).
    pub end_offset_m: [f64; 3],
    /// The body's speed at the end, m/s.
    pub end_speed_m_s: f64,
}

/// The engine's result.
#[derive(Clone, Debug)]
pub struct SitlResult {
    /// Judged from the truth, fields of `fly --json`.
    pub flight: FlightResult,
    /// The rest.
    pub report: SitlReport,
}

// Each DDS message keeps its arrival instant (spawn_reader's shape); none is read here.
#[allow(dead_code)]
enum Ev {
    Hil(MavMessage),
    HilClosed(String),
    Px4(MavHeader, MavMessage),
    Mission(Result<MissionEvent, String>, Instant),
    LocalPosition(Result<VehicleLocalPosition, String>, Instant),
    ControlMode(Result<VehicleControlMode, String>, Instant),
    Status(Result<VehicleStatus, String>, Instant),
    Imu(Result<SensorCombined, String>, Instant),
    Motors(Result<ActuatorMotors, String>, Instant),
}

fn us(t: f64) -> u64 {
    BOOT_US + (t.max(0.0) * 1e6).round() as u64
}

fn state_of(s: &str) -> Option<MissionState> {
    MissionState::ALL.into_iter().find(|m| m.as_str() == s)
}

/// ISA pressure at `h` m above sea level, hPa.
fn pressure_hpa(h: f64) -> f64 {
    1013.25 * (1.0 - 2.25577e-5 * h).powf(5.25588)
}

type Conn = Arc<dyn MavConnection<MavMessage> + Send + Sync>;

fn spawn_mav_reader(name: &str, conn: Conn, tx: mpsc::Sender<Ev>, hil: bool) {
    let _ = std::thread::Builder::new()
        .name(name.into())
        .spawn(move || {
            loop {
                match conn.recv() {
                    Ok((h, m)) => {
                        let e = if hil { Ev::Hil(m) } else { Ev::Px4(h, m) };
                        if tx.send(e).is_err() {
                            return;
                        }
                    }
                    Err(mavlink::error::MessageReadError::Io(e))
                        if e.kind() == std::io::ErrorKind::WouldBlock
                            || e.kind() == std::io::ErrorKind::TimedOut =>
                    {
                        continue;
                    }
                    Err(mavlink::error::MessageReadError::Io(e)) => {
                        if hil {
                            let _ = tx.send(Ev::HilClosed(e.to_string()));
                        }
                        return;
                    }
                    // A message of another dialect or a bad checksum: skip it.
                    Err(_) => continue,
                }
            }
        });
}

/// Wait for PX4 to connect to `listen`, at most `timeout` of real time.
fn accept(listen: &str, timeout: f64, signal: &AtomicUsize) -> Result<Conn, DdsError> {
    let listener = TcpListener::bind(listen)
        .map_err(|e| DdsError(format!("cannot listen on {listen} for PX4: {e}")))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| DdsError(e.to_string()))?;
    let start = Instant::now();
    eprintln!("aeroscrew vehicle: waiting for PX4's simulator_mavlink on {listen}");
    loop {
        match listener.accept() {
            Ok((stream, peer)) => {
                stream
                    .set_nonblocking(false)
                    .map_err(|e| DdsError(e.to_string()))?;
                let _ = stream.set_nodelay(true);
                eprintln!("aeroscrew vehicle: PX4 connected from {peer}");
                let cfg =
                    mavlink::TcpConfig::from_stream(stream).map_err(|e| DdsError(e.to_string()))?;
                let mut c = mavlink::Connectable::connect::<MavMessage>(&cfg)
                    .map_err(|e| DdsError(e.to_string()))?;
                c.set_protocol_version(mavlink::MavlinkVersion::V2);
                return Ok(Arc::new(c));
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                if start.elapsed().as_secs_f64() > timeout || signal.load(Ordering::Relaxed) != 0 {
                    return Err(DdsError(format!(
                        "PX4 did not connect to {listen} within {timeout} s"
                    )));
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => return Err(DdsError(format!("accept on {listen}: {e}"))),
        }
    }
}

/// The ground station's header.
fn gcs() -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    }
}

fn command_long(target: u8, command: mav::MavCmd, params: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        param5: params[4],
        param6: params[5],
        param7: params[6],
        command,
        target_system: target,
        target_component: 1,
        confirmation: 0,
    })
}

fn set_mode(target: u8, main: u32) -> MavMessage {
    // MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4 main mode.
    command_long(
        target,
        mav::MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, main as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// Stages of the pilot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pilot {
    /// Position mode and arm, retried each second.
    Arm,
    /// Throttle up to the home height.
    Climb,
    /// A steady hover before offboard.
    Hover,
    /// Offboard requested, retried each second.
    Offboard,
    /// Offboard: hands off.
    Flying,
    /// After the mission's end, position mode.
    Done,
}

/// Fly the world as PX4's physics engine until the flight ends.
pub fn run(sc: &SitlConfig, signal: &AtomicUsize) -> Result<SitlResult, DdsError> {
    let vc = &sc.vehicle;
    let spec = &vc.spec;
    let cfg = &spec.config;
    let hole = spec.hole.unwrap_or_else(|| drawn_hole(cfg, spec.seed));
    let expected = cfg.mission.expected_hole;
    let mut world = World::new(cfg, spec.seed, hole, spec.start.unwrap_or(expected));
    world.substeps = 1;
    world.control_on_imu = false;
    let home = world.body.p;
    let pad_z = home.z - sc.pad_drop;
    world.body.p.z = pad_z;
    // Standing on the pad, disarmed: rotors still.
    world.rotors.speeds = [0.0; 6];
    let pad_p = world.body.p;
    let geometry = cfg.vehicle.rotors;
    let max_steps = (cfg.sim.time_limit_s / world.dt).ceil() as u64;

    let mut dds = Dds::new(vc.domain_id, "px4_sitl_physics")?;
    let be = qos_best_effort();
    let pose_pub = dds.publisher::<PoseStamped>(
        &vc.mocap_topic,
        "geometry_msgs/msg/PoseStamped",
        qos_reliable(1),
    )?;
    let ev_pub = if sc.mocap_to_px4 {
        Some(dds.publisher::<msgs::VehicleOdometry>(
            topics::VEHICLE_VISUAL_ODOMETRY,
            "px4_msgs/msg/VehicleOdometry",
            qos_reliable(1),
        )?)
    } else {
        None
    };
    let ekf_params = cfg.onboard_params().ekf;
    let (tx, rx) = mpsc::channel::<Ev>();
    let ev_sub = dds.subscription::<MissionEvent>(
        topics::MISSION_EVENTS,
        "aeroscrew_msgs/msg/MissionEvent",
        qos_reliable(100),
    )?;
    let lp_sub = dds.subscription::<VehicleLocalPosition>(
        &msgs::versioned(
            topics::VEHICLE_LOCAL_POSITION,
            VehicleLocalPosition::MESSAGE_VERSION,
        ),
        "px4_msgs/msg/VehicleLocalPosition",
        be.clone(),
    )?;
    let mode_sub = dds.subscription::<VehicleControlMode>(
        topics::VEHICLE_CONTROL_MODE,
        "px4_msgs/msg/VehicleControlMode",
        be.clone(),
    )?;
    let imu_sub = dds.subscription::<SensorCombined>(
        topics::SENSOR_COMBINED,
        "px4_msgs/msg/SensorCombined",
        be.clone(),
    )?;
    let mot_sub = dds.subscription::<ActuatorMotors>(
        topics::ACTUATOR_MOTORS,
        "px4_msgs/msg/ActuatorMotors",
        be,
    )?;
    spawn_reader("events", ev_sub, tx.clone(), Ev::Mission);
    spawn_reader("local_position", lp_sub, tx.clone(), Ev::LocalPosition);
    spawn_reader("control_mode", mode_sub, tx.clone(), Ev::ControlMode);
    let status_sub = dds.subscription::<VehicleStatus>(
        &msgs::versioned(topics::VEHICLE_STATUS, VehicleStatus::MESSAGE_VERSION),
        "px4_msgs/msg/VehicleStatus",
        qos_best_effort(),
    )?;
    spawn_reader("status", status_sub, tx.clone(), Ev::Status);
    spawn_reader("imu", imu_sub, tx.clone(), Ev::Imu);
    spawn_reader("motors", mot_sub, tx.clone(), Ev::Motors);

    let emulator = match &vc.servo_link {
        Some(l) => Some(
            Emulator::start(ControlTable::new(vc.servo_id), Some(l))
                .map_err(|e| DdsError(format!("servo emulator at `{}`: {e}", l.display())))?,
        ),
        None => None,
    };
    let hil = accept(&sc.listen, vc.wait_timeout, signal)?;
    spawn_mav_reader("hil", hil.clone(), tx.clone(), true);
    let pilot: Conn = {
        let mut c = mavlink::connect::<MavMessage>(&format!("udpout:{}", sc.pilot_link))
            .map_err(|e| DdsError(format!("the pilot's link to {}: {e}", sc.pilot_link)))?;
        c.set_protocol_version(mavlink::MavlinkVersion::V2);
        Arc::new(c)
    };
    spawn_mav_reader("pilot", pilot.clone(), tx, false);
    let mocap_epoch = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0);

    let mut noise = Noise({
        use rand::SeedableRng;
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(spec.seed);
        r.set_stream(21);
        r
    });
    let mut judge = Judge::new();
    let mut names: std::collections::HashSet<&'static str> = Default::default();
    let mut name_of = |s: &str| -> &'static str {
        if let Some(n) = names.get(s) {
            return n;
        }
        if names.len() >= 64 {
            return "unknown";
        }
        let n: &'static str = Box::leak(s.to_string().into_boxed_str());
        names.insert(n);
        n
    };
    let mut report = SitlReport::default();
    let mut rotor_cmd = [0.0; 6];
    let mut servo_cmd = ServoCommand::default();
    let mut crash: Option<String> = None;
    let mut ended_for: Option<String> = None;
    let mut mission_end: Option<(String, String)> = None;
    let mut end_event_at: Option<f64> = None;
    let mut on_pad = true;
    // PX4's state as the pilot sees it (HEARTBEAT) and as DDS tells (vehicle_control_mode).
    let mut px4_armed = false;
    // PX4's MAV_SYS_ID (instance + 1 in SITL), from its heartbeat.
    let mut px4_sysid: Option<u8> = None;
    let mut px4_main: Option<u32> = None;
    let mut allocator_on = true;
    // PX4's changes of `flag_control_allocation_enabled` and of its nav state, by PX4 time.
    let mut mode_changes: Vec<(u64, bool)> = Vec::new();
    let mut nav_changes: Vec<(u64, u8)> = Vec::new();
    let mut stage = Pilot::Arm;
    let mut stage_t = 0.0;
    let mut last_cmd_t = f64::NEG_INFINITY;
    let mut last_hb_t = f64::NEG_INFINITY;
    let mut last_stick_t = f64::NEG_INFINITY;
    let mut steady_since: Option<f64> = None;
    let mut leaving_at: Option<f64> = None;
    // Lockstep.
    let mut await_px4: Option<u64> = None;
    let mut newest_forwarded: u64 = 0;
    let mut newest_answered: u64 = 0;
    let mut runtime_live = false;
    // The truth's marker-frame position in PX4's local frame, by PX4 time (2 s kept).
    let mut truth: VecDeque<(u64, Vec3)> = VecDeque::with_capacity(2048);
    let mut ekf_sq_sum = 0.0;
    let mut ekf_sq_n = 0u64;
    let mut ekf_valid_seen = false;
    let mut hold: Option<(f64, Vec3)> = None;
    // Since the runtime's newest command while offboard: the body's position then, and the
    // flight after it.
    let mut since_cmd: Option<(Vec3, RuntimeLossReport)> = None;
    // PX4 was seen in offboard by its nav state.
    let mut offboard_nav_seen = false;
    // Everything PX4's mixer sent and every command of the runtime, compared at the end.
    let mut outputs: Vec<HilOutput> = Vec::new();
    let mut commands: Vec<RuntimeCommand> = Vec::new();
    let mut fwd_iv: Vec<f64> = Vec::new();
    let start = Instant::now();
    let mut origin = start;
    let mut t = 0.0;
    let speed = vc.speed;

    'flight: while world.step < max_steps {
        t = world.t();
        if signal.load(Ordering::Relaxed) != 0 {
            ended_for.get_or_insert("signal".into());
            break;
        }
        let due = origin + Duration::from_secs_f64(t / speed);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        } else {
            // Never burst ahead to catch up with the wall clock.
            origin += now - due;
        }
        // Servo.
        if let Some(e) = &emulator {
            let tab = e.table.lock().unwrap_or_else(|p| p.into_inner());
            servo_cmd = tab.servo_command(world.servo.theta);
            report.servo_turned |= servo_cmd.enabled;
        }
        // Sensors as delivered in this step.
        if let Some(inp) = world.sense() {
            if let Some(imu) = inp.imu {
                let r_wb = *world.body.q.to_rotation_matrix().matrix();
                let f = frames::b_to_frd(&imu.accel_b);
                let g = frames::b_to_frd(&imu.gyro_b);
                // The earth field in FRD: R_FL (L = NED) applied to the NED field.
                let r_lf = frames::r_lw() * r_wb * frames::r_bf();
                let m = r_lf.transpose() * Vec3::from(MAG_NED_GAUSS);
                let m = m + noise.vec(MAG_NOISE_GAUSS);
                let alt = BARO_HOME_ALT_M + world.body.p.z + noise.vec(BARO_NOISE_M).x;
                let stamp = us(t);
                let _ = hil.send(
                    &MavHeader::default(),
                    &MavMessage::HIL_SENSOR(mav::HIL_SENSOR_DATA {
                        time_usec: stamp,
                        xacc: f[0],
                        yacc: f[1],
                        zacc: f[2],
                        xgyro: g[0],
                        ygyro: g[1],
                        zgyro: g[2],
                        xmag: m.x as f32,
                        ymag: m.y as f32,
                        zmag: m.z as f32,
                        abs_pressure: pressure_hpa(alt) as f32,
                        diff_pressure: 0.0,
                        pressure_alt: alt as f32,
                        temperature: 15.0,
                        fields_updated: mav::HilSensorUpdatedFlags::from_bits_truncate(0x1bff),
                    }),
                );
                report.hil_sensor += 1;
                await_px4 = Some(stamp);
            }
            if let Some(m) = inp.mocap {
                if let Some(o) = &ev_pub {
                    let _ = o.publish(crate::runtime::px4_odometry(
                        us(t),
                        t - m.t_capture,
                        &m.p_wb,
                        &m.q_wb,
                        &ekf_params,
                    ));
                }
                let (p, q) = vc.mocap_frame.w_to_pose(&m.p_wb, &m.q_wb);
                let _ = pose_pub.publish(mocap_pose(p, q, mocap_epoch + m.t_capture));
            }
            if let Some(e) = &emulator {
                e.table
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .set_present(&inp.servo, world.servo.omega);
            }
        }
        // Lockstep waits (see the module doc).
        let waited = Instant::now();
        let deadline = waited + Duration::from_secs_f64(LOCKSTEP_WAIT_S);
        loop {
            let lag_us = (RUNTIME_LAG_S * 1e6) as u64;
            let px4_pending = await_px4.is_some() && allocator_on;
            // In offboard PX4 answers no sample by itself; that it keeps up shows in the
            // samples it forwards (one at least every 12 ms of its time).
            let runtime_pending = !allocator_on
                && runtime_live
                && (newest_answered < newest_forwarded && newest_forwarded + lag_us <= us(t)
                    || newest_forwarded + PX4_LAG_US < us(t));
            let ev = if px4_pending || runtime_pending {
                match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                    Ok(e) => Some(e),
                    Err(_) => {
                        report.lockstep_timeouts += 1;
                        await_px4 = None;
                        // The runtime stopped answering: run free until it answers again.
                        if runtime_pending {
                            runtime_live = false;
                        }
                        None
                    }
                }
            } else {
                rx.try_recv().ok()
            };
            let Some(ev) = ev else {
                if px4_pending || runtime_pending {
                    continue;
                }
                break;
            };
            match ev {
                Ev::Hil(MavMessage::HIL_ACTUATOR_CONTROLS(c)) => {
                    report.hil_actuator_controls += 1;
                    if await_px4.is_some_and(|s| c.time_usec >= s) {
                        await_px4 = None;
                    }
                    let armed = c.mode.bits() & 128 != 0;
                    if outputs.len() < MAX_OUTPUTS_KEPT {
                        let mut controls = [0f32; 6];
                        controls.copy_from_slice(&c.controls[..6]);
                        outputs.push(HilOutput {
                            px4_us: c.time_usec,
                            sim_us: us(t),
                            controls,
                        });
                    }
                    for (i, &r) in MOTOR_ROTOR.iter().enumerate() {
                        let u = c.controls[i];
                        rotor_cmd[r] = if armed && u.is_finite() {
                            geometry.speed_max * (u.clamp(0.0, 1.0) as f64)
                        } else {
                            0.0
                        };
                    }
                }
                Ev::Hil(_) => {}
                Ev::HilClosed(e) => {
                    ended_for = Some(format!("PX4 closed the simulator link: {e}"));
                    break 'flight;
                }
                Ev::Px4(hdr, MavMessage::HEARTBEAT(h)) => {
                    if h.autopilot == mav::MavAutopilot::MAV_AUTOPILOT_PX4 {
                        px4_sysid = Some(hdr.system_id as u8);
                        px4_armed = h.base_mode.bits() & 128 != 0;
                        px4_main = Some((h.custom_mode >> 16) & 0xff);
                    }
                }
                Ev::Px4(_, MavMessage::STATUSTEXT(s)) => {
                    if (s.severity as u8) <= (mav::MavSeverity::MAV_SEVERITY_WARNING as u8)
                        && report.px4_warnings.len() < 50
                    {
                        let text: String = s
                            .text
                            .iter()
                            .take_while(|&&b| b != 0)
                            .map(|&b| b as char)
                            .collect();
                        report.px4_warnings.push(format!("{t:.2} {text}"));
                    }
                }
                Ev::Px4(..) => {}
                Ev::ControlMode(Ok(m), _) => {
                    allocator_on = m.flag_control_allocation_enabled;
                    if mode_changes.last().is_none_or(|c| c.1) != allocator_on {
                        mode_changes.push((m.timestamp, allocator_on));
                    }
                }
                Ev::Status(Ok(m), _) => {
                    if m.nav_state == NAV_STATE_OFFBOARD {
                        offboard_nav_seen = true;
                    } else if offboard_nav_seen
                        && let Some((p0, l)) = &mut since_cmd
                        && l.deviation_at_offboard_end_m.is_none()
                    {
                        l.deviation_at_offboard_end_m = Some((world.body.p - *p0).norm());
                        l.max_deviation_after_offboard_m = l.deviation_at_offboard_end_m;
                    }
                    if nav_changes.last().is_none_or(|n| n.1 != m.nav_state) {
                        nav_changes.push((m.nav_state_timestamp, m.nav_state));
                    }
                }
                Ev::Status(Err(_), _) => {}
                Ev::ControlMode(Err(_), _) => {}
                Ev::Imu(Ok(m), _) => {
                    if !allocator_on && newest_forwarded > 0 && m.timestamp > newest_forwarded {
                        fwd_iv.push((m.timestamp - newest_forwarded) as f64 * 1e-3);
                    }
                    newest_forwarded = newest_forwarded.max(m.timestamp);
                }
                Ev::Imu(Err(_), _) => {}
                Ev::Motors(Ok(m), _) => {
                    report.commands.runtime_commands += 1;
                    if report.offboard_ended_s.is_none() {
                        since_cmd = Some((
                            world.body.p,
                            RuntimeLossReport {
                                last_command_s: t,
                                ..RuntimeLossReport::default()
                            },
                        ));
                    }
                    // A sample the runtime answered was forwarded, seen here or not.
                    newest_forwarded = newest_forwarded.max(m.timestamp_sample);
                    if commands.len() < MAX_OUTPUTS_KEPT {
                        let mut outputs = [0f32; 6];
                        for (k, v) in outputs.iter_mut().enumerate() {
                            *v = m.control[k].max(0.0).sqrt();
                        }
                        commands.push(RuntimeCommand {
                            sample_us: m.timestamp_sample,
                            outputs,
                        });
                    }
                    newest_answered = newest_answered.max(m.timestamp_sample);
                    if m.timestamp_sample >= newest_forwarded {
                        runtime_live = true;
                    }
                }
                Ev::Motors(Err(_), _) => {}
                Ev::LocalPosition(Ok(lp), _) => {
                    let valid = lp.xy_valid && lp.z_valid;
                    if valid {
                        ekf_valid_seen = true;
                    }
                    if ekf_valid_seen {
                        report.ekf.samples += 1;
                        if !valid {
                            report.ekf.invalid += 1;
                        } else if let Some(&(_, p)) = truth
                            .iter()
                            .min_by_key(|(ts, _)| ts.abs_diff(lp.timestamp_sample))
                        {
                            let e = (Vec3::new(lp.x as f64, lp.y as f64, lp.z as f64) - p).norm();
                            let m = report.ekf.max_error_m.get_or_insert(0.0);
                            *m = m.max(e);
                            if stage == Pilot::Flying && report.offboard_ended_s.is_none() {
                                let m = report.ekf.max_error_offboard_m.get_or_insert(0.0);
                                *m = m.max(e);
                                ekf_sq_sum += e * e;
                                ekf_sq_n += 1;
                            }
                        }
                    }
                }
                Ev::LocalPosition(Err(_), _) => {}
                Ev::Mission(Ok(e), _) => {
                    if !e.to.is_empty() {
                        if let (Some(from), Some(to)) = (state_of(&e.from), state_of(&e.to)) {
                            judge.on_transition(from, to, name_of(&e.reason), t, &world, cfg);
                        }
                    } else if !e.end.is_empty() && mission_end.is_none() {
                        mission_end = Some((e.end.clone(), e.reason.clone()));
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
        origin += waited.elapsed();

        // The pilot.
        let offboard = px4_main == Some(PX4_MAIN_OFFBOARD);
        if px4_armed && report.armed_s.is_none() {
            report.armed_s = Some(t);
        }
        let send = |m: &MavMessage| {
            let _ = pilot.send(&gcs(), m);
        };
        if t - last_hb_t >= 1.0 {
            last_hb_t = t;
            send(&MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: mav::MavType::MAV_TYPE_GCS,
                autopilot: mav::MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: mav::MavModeFlag::empty(),
                system_status: mav::MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }));
        }
        let height = world.body.p.z - pad_z;
        let throttle: i16 = match stage {
            Pilot::Arm => 0,
            // Up at a fifth of full stick until 2 cm short of the home height.
            Pilot::Climb => 700,
            _ => 500,
        };
        if t - last_stick_t >= 0.05 {
            last_stick_t = t;
            send(&MavMessage::MANUAL_CONTROL(mav::MANUAL_CONTROL_DATA {
                x: 0,
                y: 0,
                z: throttle,
                r: 0,
                buttons: 0,
                target: px4_sysid.unwrap_or(1),
            }));
        }
        let retry = t - last_cmd_t >= 1.0;
        match stage {
            Pilot::Arm if px4_armed && px4_main == Some(PX4_MAIN_POSCTL) => {
                stage = Pilot::Climb;
                stage_t = t;
            }
            Pilot::Arm if retry && px4_sysid.is_some() => {
                last_cmd_t = t;
                let id = px4_sysid.unwrap_or(1);
                send(&set_mode(id, PX4_MAIN_POSCTL));
                send(&command_long(
                    id,
                    mav::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ));
            }
            Pilot::Climb if height >= sc.pad_drop - 0.02 => {
                stage = Pilot::Hover;
                stage_t = t;
            }
            Pilot::Hover => {
                // PX4's position hold, not the mission's: a few cm off the home pose is steady.
                let steady = world.body.v.norm() < 0.1 && (world.body.p - home).norm() < 0.2;
                if !steady {
                    steady_since = None;
                } else if steady_since.is_none() {
                    steady_since = Some(t);
                }
                if steady_since.is_some_and(|s| t - s >= sc.hover_before_offboard_s) {
                    stage = Pilot::Offboard;
                    stage_t = t;
                    last_cmd_t = f64::NEG_INFINITY;
                }
            }
            Pilot::Offboard if offboard => {
                stage = Pilot::Flying;
                leaving_at = sc.leave_offboard_after_s.map(|s| t + s);
                report.offboard_engaged_s = Some(t);
                report.offboard_engaged_offset_m = Some((world.body.p - home).into());
            }
            Pilot::Offboard if retry => {
                last_cmd_t = t;
                send(&set_mode(px4_sysid.unwrap_or(1), PX4_MAIN_OFFBOARD));
            }
            Pilot::Flying if !offboard && report.offboard_ended_s.is_none() => {
                report.offboard_ended_s = Some(t);
                let at_end = end_event_at.is_some_and(|e| t - e >= 1.0);
                let by_pilot = leaving_at.is_some_and(|l| t >= l);
                report.offboard_end = Some(
                    if at_end {
                        "mission_end"
                    } else if by_pilot {
                        "pilot"
                    } else {
                        "px4"
                    }
                    .into(),
                );
                if !at_end {
                    hold = Some((t, world.body.p));
                }
            }
            Pilot::Flying
                if retry
                    && (end_event_at.is_some_and(|e| t - e >= 1.0)
                        || leaving_at.is_some_and(|l| t >= l)) =>
            {
                last_cmd_t = t;
                send(&set_mode(px4_sysid.unwrap_or(1), PX4_MAIN_POSCTL));
            }
            Pilot::Flying if report.offboard_ended_s.is_some() => {
                stage = Pilot::Done;
                stage_t = t;
            }
            _ => {}
        }
        let _ = stage_t;
        if let Some((t0, p0)) = hold {
            let h = report.hold.get_or_insert(HoldReport {
                from_s: t0,
                ..HoldReport::default()
            });
            h.duration_s = t - t0;
            h.max_deviation_m = h.max_deviation_m.max((world.body.p - p0).norm());
        }
        if report
            .offboard_ended_s
            .is_some_and(|e| t - e >= sc.after_offboard_s)
        {
            break;
        }
        if report.offboard_engaged_s.is_none() && start.elapsed().as_secs_f64() > vc.wait_timeout {
            ended_for = Some(format!(
                "offboard not engaged within {} s (pilot stage {stage:?}, PX4 armed {px4_armed}, main mode {px4_main:?})",
                vc.wait_timeout
            ));
            break;
        }

        if truth.len() >= 2000 {
            truth.pop_front();
        }
        truth.push_back((
            us(t),
            Vec3::from(frames::w_to_local(&world.p_wb()).map(f64::from)),
        ));

        let contact = world.physics(&rotor_cmd, &servo_cmd);
        if let Some((p0, l)) = &mut since_cmd {
            let since = world.t() - l.last_command_s;
            let d = (world.body.p - *p0).norm();
            l.duration_s = since;
            l.max_deviation_m = l.max_deviation_m.max(d);
            l.end_deviation_m = d;
            if let Some(m) = &mut l.max_deviation_after_offboard_m {
                *m = m.max(d);
            }
            let up = world.body.rotation()[(2, 2)].clamp(-1.0, 1.0);
            l.max_tilt_deg = l.max_tilt_deg.max(up.acos().to_degrees());
            if contact.normal <= 0.0 && l.contact_released_after_s.is_none() {
                l.contact_released_after_s = Some(since);
            }
            if since >= 0.5 * l.track.len() as f64 && l.track.len() < 1200 {
                let e = world.body.p - *p0;
                l.track.push([since, e.x, e.y, e.z, contact.normal]);
            }
        }
        judge.on_physics_step(t, &contact, &world, cfg);
        // The pad: the body rests on it until the rotors lift it.
        let b = &mut world.body;
        if b.p.z <= pad_z {
            if !on_pad && b.v.z < -1.0 {
                crash = Some(format!("hit the ground at {:.2} m/s", -b.v.z));
                break;
            }
            let yaw = {
                let r = b.rotation();
                r[(1, 0)].atan2(r[(0, 0)])
            };
            b.p = Vec3::new(
                if on_pad { pad_p.x } else { b.p.x },
                if on_pad { pad_p.y } else { b.p.y },
                pad_z,
            );
            b.v = Vec3::zeros();
            b.omega = Vec3::zeros();
            b.a = Vec3::zeros();
            b.q = Quat::from_euler_angles(0.0, 0.0, yaw);
            on_pad = true;
        } else if on_pad && b.p.z > pad_z + 0.005 {
            on_pad = false;
            report.airborne_s.get_or_insert(t);
        }
        if let Some(c) = world.crash(cfg) {
            crash = Some(c);
            break;
        }
    }
    report.commands = CommandReport {
        runtime_commands: report.commands.runtime_commands,
        forwarded_interval_ms: quantiles(&mut fwd_iv),
        ..compare_commands(&outputs, &commands, &mode_changes, &nav_changes)
    };
    if ekf_sq_n > 0 {
        report.ekf.rms_error_offboard_m = Some((ekf_sq_sum / ekf_sq_n as f64).sqrt());
    }
    if let (Some("px4"), Some((_, mut l))) = (report.offboard_end.as_deref(), since_cmd) {
        let t0 = us(l.last_command_s);
        let after: Vec<&(u64, u8)> = nav_changes.iter().filter(|n| n.0 >= t0).collect();
        l.offboard_ended_after_s = after
            .iter()
            .find(|n| n.1 != NAV_STATE_OFFBOARD)
            .map(|n| (n.0 - t0) as f64 * 1e-6);
        l.px4_nav_states = after.iter().map(|n| n.1).collect();
        report.runtime_loss = Some(l);
    }
    report.px4_main_mode_at_end = px4_main;
    report.end_offset_m = (world.body.p - home).into();
    report.end_speed_m_s = world.body.v.norm();
    report.px4_armed_at_end = px4_armed;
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
        ended_for,
        crash,
    );
    drop(emulator);
    Ok(SitlResult { flight: r, report })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn out(px4_us: u64, u: f32) -> HilOutput {
        HilOutput {
            px4_us,
            sim_us: px4_us + 1000,
            controls: [u; 6],
        }
    }

    fn cmd(sample_us: u64, u: f32) -> RuntimeCommand {
        RuntimeCommand {
            sample_us,
            outputs: [u; 6],
        }
    }

    #[test]
    fn outputs_are_judged_by_px4_time_not_by_arrival() {
        // Allocator off at 100 ms, back on at 200 ms (PX4 time, us).
        let modes = [(100_000, false), (200_000, true)];
        let nav = [(100_000, 14), (200_000, 2)];
        let outputs = [
            out(96_000, 0.500),
            // PX4's step of the switch: its allocator's last output, not offboard.
            out(100_000, 0.501),
            // The runtime's command for the sample of 104 ms, whatever the order it reached
            // the engine in (the list below is not in arrival order).
            out(108_000, 0.600),
            out(112_000, 0.600),
            // Equal to no command: counted, and reported.
            out(120_000, 0.700),
            // A command for a later sample cannot be what PX4 sent at 124 ms.
            out(124_000, 0.650),
            out(200_000, 0.400),
            out(204_000, 0.400),
        ];
        let commands = [cmd(128_000, 0.650), cmd(104_000, 0.600)];
        let r = compare_commands(&outputs, &commands, &modes, &nav);
        assert_eq!(r.hil_controls_offboard, 4);
        assert_eq!(r.matched, 2);
        assert_eq!(r.unmatched, 2);
        assert_eq!(r.never_applied, 0);
        let u = &r.unmatched_outputs;
        assert_eq!(u.len(), 2);
        assert_eq!(u[0].px4_time_us, 120_000);
        assert_eq!(u[0].runtime_commands_before, 1);
        assert_eq!(u[0].nearest.map(|n| n.0), Some(104_000));
        assert_eq!(u[0].control_mode, Some((100_000, false)));
        assert_eq!(u[0].nav_state, Some((100_000, 14)));
        assert!((u[0].diff_from_last_allocator_output.unwrap() - 0.199).abs() < 1e-6);
        assert_eq!(u[1].px4_time_us, 124_000);
        // The first carrier of the command of 104 ms came 4 ms after it (PX4 clock).
        assert_eq!(r.px4_lag_ms, Some([4.0, 4.0, 4.0]));
        assert_eq!(r.lag_ms, Some([5.0, 5.0, 5.0]));
    }

    #[test]
    fn offboard_is_the_open_interval_between_the_switches() {
        let modes = [(100, false), (200, true), (300, false)];
        assert!(!offboard_at(&modes, 50));
        assert!(!offboard_at(&modes, 100));
        assert!(offboard_at(&modes, 101));
        assert!(offboard_at(&modes, 199));
        assert!(!offboard_at(&modes, 200));
        assert!(!offboard_at(&modes, 250));
        assert!(offboard_at(&modes, 301));
        assert!(!offboard_at(&[], 301));
    }
}
