//! The simulated world of one flight (truth): rigid body, rotors, wall and screw, servo and
//! sensors, with the faults of the scenario. `flight::fly` closes the loop through the onboard
//! software; the benches step it from outside.

use aeroscrew_onboard::control::allocation::ROTORS;
use aeroscrew_onboard::math::{Vec3, v3};
use aeroscrew_onboard::{ImuSample, Inputs, MocapSample, ServoCommand, ServoFeedback};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{Faults, SimConfig};
use crate::rigid_body::{MassProperties, RigidBody};
use crate::rotors::Rotors;
use crate::sensors::{Imu, Mocap};
use crate::servo::Servo;
use crate::truth::{ModelError, VehicleTruth};
use crate::vibration::RotorVibration;
use crate::wall::{ContactForces, PlateError, Wall};

/// Streams of the seed, so that one sensor's draws do not shift another's.
pub(crate) const STREAM_HOLE: u64 = 1;
const STREAM_IMU: u64 = 2;
const STREAM_MOCAP: u64 = 3;
const STREAM_SERVO: u64 = 4;
const STREAM_FAULT: u64 = 5;
/// The model error (the true vehicle around the onboard model): its own stream, so that drawing
/// it leaves every other draw of the seed as it was without model error.
const STREAM_MODEL: u64 = 6;
/// The rotor vibration's imbalances and phases (`vibration`): its own stream, so that turning the
/// vibration on or off leaves every other draw of the seed as it was.
const STREAM_VIBRATION: u64 = 7;
// The plate's pose error (`wall.pose_error_*`).
const STREAM_PLATE: u64 = 8;

/// The random stream `stream` of `seed`.
pub(crate) fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

fn raised_cosine(t: f64, start: f64, dur: f64) -> f64 {
    if t < start || t > start + dur {
        0.0
    } else {
        0.5 * (1.0 - (std::f64::consts::TAU * (t - start) / dur).cos())
    }
}

/// Truth of one flight.
#[derive(Clone, Debug)]
pub struct World {
    /// Physics step, s.
    pub dt: f64,
    /// Physics steps per onboard control period (without `control_on_imu`).
    pub substeps: u64,
    /// The onboard software runs on each delivered IMU sample rather than every `substeps`
    /// steps (set by `imu.poll_interval_s > 0`: the delivery of PX4's DDS link).
    pub control_on_imu: bool,
    /// Physics steps taken.
    pub step: u64,
    /// The vehicle's rigid body.
    pub body: RigidBody,
    /// Its mass properties.
    pub mass_props: MassProperties,
    /// TCP from the centre of mass (the rigid body's reference point), in B, m (truth).
    pub p_bt: Vec3,
    /// The marker-frame origin (B's origin, what the motion capture tracks and the onboard
    /// software calls p_WB) from the centre of mass, in B, m.
    pub p_cb: Vec3,
    /// This flight's model error (the true vehicle against the onboard model).
    pub model_error: ModelError,
    /// This flight's plate-pose error (the true plate against the mission's belief).
    pub plate_error: PlateError,
    /// Rotors.
    pub rotors: Rotors,
    /// Wall, plate, hole and screw.
    pub wall: Wall,
    /// Screwdriver servo.
    pub servo: Servo,
    /// Contact forces of the last physics step.
    pub contact: ContactForces,
    /// Where the body started, m (for the fly-away rule).
    pub start: Vec3,
    imu: Imu,
    mocap: Mocap,
    rng_imu: ChaCha8Rng,
    rng_mocap: ChaCha8Rng,
    rng_servo: ChaCha8Rng,
    rng_fault: ChaCha8Rng,
    pending_imu: Option<ImuSample>,
    pending_mocap: Option<MocapSample>,
    faults: Faults,
    body_drag: f64,
    bias_applied: bool,
    hubs: [Vec3; ROTORS],
    /// The farthest hub from the centre of mass, m (the rotor-strike check's early out).
    hub_reach: f64,
    /// The crash rule's tilt limit this world was built with, deg, and its cosine (the tilt
    /// check's early out).
    crash_tilt_deg: f64,
    crash_tilt_cos: f64,
    speed_max: f64,
}

impl World {
    /// The world at the start of a mission: hovering with the TCP `mission.home_distance` in front
    /// of the believed wall at `start` (y, z from the plate centre), the true hole at `hole`.
    pub fn new(cfg: &SimConfig, seed: u64, hole: [f64; 2], start: [f64; 2]) -> Self {
        let veh = &cfg.vehicle;
        let geometry = veh.rotors;
        let model_error = ModelError::draw(&cfg.uncertainty, &mut rng_for(seed, STREAM_MODEL));
        let truth = VehicleTruth::new(veh, &model_error);
        let plate_error = PlateError::draw(&cfg.wall, &mut rng_for(seed, STREAM_PLATE));
        // Spinning at the model's hover speed (what the onboard software commands at start).
        let hover_speed = (veh.mass * aeroscrew_onboard::params::GRAVITY
            / (6.0 * geometry.tilt_deg.to_radians().cos() * geometry.thrust_coefficient))
            .sqrt();
        let mut rotors = Rotors::new(
            truth.effectiveness,
            geometry.speed_max,
            truth.rotor_time_constants,
            hover_speed,
        );
        if let Some(s) = cfg.faults.rotor_thrust_scale {
            rotors.thrust_scale = s;
        }
        // The rigid body's reference point is the centre of mass; B's origin starts where the
        // onboard model would put it for the TCP at the start.
        let p_cb = -truth.p_bc;
        let p_bt = truth.p_bt - truth.p_bc;
        let p_bt_model = v3(veh.p_bt);
        let m = &cfg.mission;
        let start_tcp = Vec3::new(
            m.wall_x + m.home_distance,
            m.plate_center[0] + start[0],
            m.plate_center[1] + start[1],
        );
        let mut rng_imu = rng_for(seed, STREAM_IMU);
        let mut imu = Imu::new(cfg.imu, &mut rng_imu);
        if let Some(k) = cfg.faults.imu_noise_scale {
            imu.noise_scale = k;
        }
        if truth.r_bi != aeroscrew_onboard::math::Mat3::identity() {
            imu.r_bi = Some(truth.r_bi);
        }
        imu.vibration = RotorVibration::new(
            &cfg.imu,
            &truth,
            std::array::from_fn(|i| geometry.spin(i)),
            hover_speed,
            &mut rng_for(seed, STREAM_VIBRATION),
        );
        let mut mocap = Mocap::new(cfg.mocap);
        mocap.p_cb = p_cb;
        let mut servo_params = cfg.servo;
        servo_params.torque_constant *= truth.servo_torque_factor;
        let start_cm = start_tcp - p_bt_model - p_cb;
        let dt = cfg.sim.dt;
        Self {
            dt,
            substeps: (1.0 / (cfg.onboard.rate_hz.0 * dt)).round().max(1.0) as u64,
            control_on_imu: cfg.imu.poll_interval_s > 0.0,
            step: 0,
            body: RigidBody::at_rest(start_cm),
            mass_props: MassProperties::new(truth.mass, truth.inertia),
            p_bt,
            p_cb,
            model_error,
            plate_error,
            rotors,
            wall: Wall::new(plate_error.apply(&cfg.wall), cfg.screw, hole),
            servo: Servo::new(servo_params),
            contact: ContactForces::default(),
            start: start_cm,
            imu,
            mocap,
            rng_imu,
            rng_mocap: rng_for(seed, STREAM_MOCAP),
            rng_servo: rng_for(seed, STREAM_SERVO),
            rng_fault: rng_for(seed, STREAM_FAULT),
            pending_imu: None,
            pending_mocap: None,
            faults: cfg.faults.clone(),
            body_drag: cfg.sim.body_drag,
            bias_applied: false,
            // Rotor hubs from the centre of mass, for the rotor-strike check.
            hubs: truth.hubs,
            hub_reach: truth.hubs.iter().map(|h| h.norm()).fold(0.0, f64::max),
            crash_tilt_deg: cfg.sim.crash_tilt_deg,
            crash_tilt_cos: cfg.sim.crash_tilt_deg.to_radians().cos(),
            speed_max: geometry.speed_max,
        }
    }

    /// Whether the next [`World::sense`] is a control period of the onboard software.
    pub fn control_due(&self) -> bool {
        if self.control_on_imu {
            self.pending_imu.is_some() || self.imu.will_deliver(self.t())
        } else {
            self.period_due()
        }
    }

    /// Present time, s.
    pub fn t(&self) -> f64 {
        // Below 2^63 the signed conversion (one instruction on x86-64) is the unsigned one's
        // value: both round the same integer to the nearest f64.
        let steps = if self.step < 1 << 63 {
            self.step as i64 as f64
        } else {
            self.step as f64
        };
        steps * self.dt
    }

    /// Whether this step is a control period without `control_on_imu` (every `substeps` steps):
    /// the usual power of two by a mask rather than a 64-bit division.
    fn period_due(&self) -> bool {
        if self.substeps.is_power_of_two() {
            self.step & (self.substeps - 1) == 0
        } else {
            self.step.is_multiple_of(self.substeps)
        }
    }

    /// The TCP in W, m.
    pub fn p_wt(&self) -> Vec3 {
        self.body.p + self.body.rotation() * self.p_bt
    }

    /// The IMU (truth: its biases, misalignment and the rotors' vibration).
    pub fn imu(&self) -> &Imu {
        &self.imu
    }

    /// The IMU, to change it from outside (the benches time the world without its vibration).
    pub fn imu_mut(&mut self) -> &mut Imu {
        &mut self.imu
    }

    /// B's origin (the marker frame, the onboard software's p_WB) in W, m.
    pub fn p_wb(&self) -> Vec3 {
        self.body.p + self.body.rotation() * self.p_cb
    }

    /// The sensors sample the present truth (with the sensor faults); on a control step, what
    /// the onboard software receives.
    pub fn sense(&mut self) -> Option<Inputs> {
        let t = self.t();
        if let Some(b) = self.faults.accel_bias_step
            && !self.bias_applied
            && t >= b[0]
        {
            self.imu.accel_bias += Vec3::new(b[1], b[2], b[3]);
            self.bias_applied = true;
        }
        self.imu.sample(t, &self.body, &mut self.rng_imu);
        let in_gap = self
            .faults
            .mocap_gaps
            .iter()
            .any(|g| t >= g[0] && t < g[0] + g[1]);
        let loss = self.faults.mocap_packet_loss;
        let lost = in_gap || (loss > 0.0 && self.rng_fault.random::<f64>() < loss);
        self.mocap.sample(t, &self.body, lost, &mut self.rng_mocap);
        if let Some(s) = self.imu.deliver(t) {
            self.pending_imu = Some(s);
        }
        if let Some(s) = self.mocap.deliver(t) {
            self.pending_mocap = Some(s);
        }
        let control = if self.control_on_imu {
            self.pending_imu.is_some()
        } else {
            self.period_due()
        };
        control.then(|| Inputs {
            t,
            imu: self.pending_imu.take(),
            mocap: self.pending_mocap.take(),
            servo: ServoFeedback {
                current: self.servo.current_reading(&mut self.rng_servo),
                position: self.servo.theta,
            },
        })
    }

    /// The true external force on the body now (contact, wind, gust, drag), W, N: what the
    /// onboard wrench estimate of Eq. (9) estimates.
    pub fn external_force_w(&self) -> Vec3 {
        self.contact.force_w + v3(self.faults.wind) + self.gust(self.t())
            - self.body.v * self.body_drag
    }

    fn gust(&self, t: f64) -> Vec3 {
        self.faults.gust.map_or(Vec3::zeros(), |g| {
            Vec3::new(g[2], g[3], g[4]) * raised_cosine(t, g[0], g[1])
        })
    }

    /// Whether rotor commands are flyable (finite, within [0, speed_max]).
    pub fn commands_valid(&self, rotor_cmd: &[f64; ROTORS]) -> bool {
        rotor_cmd
            .iter()
            .all(|w| w.is_finite() && *w >= 0.0 && *w <= self.speed_max * (1.0 + 1e-9))
    }

    /// One physics step under the commands: wall contact, servo, rotors, disturbances, rigid body.
    pub fn physics(
        &mut self,
        rotor_cmd: &[f64; ROTORS],
        servo_cmd: &ServoCommand,
    ) -> ContactForces {
        let (dt, t) = (self.dt, self.t());
        let gust = self.gust(t);
        let body = &mut self.body;
        let r_wb = body.rotation();
        let p_wt = body.p + r_wb * self.p_bt;
        let v_wt = body.v + r_wb * body.omega.cross(&self.p_bt);
        // The tool's axis and the body's rate in W: set by the wall in the steps that read them.
        let contact = self.wall.step_with_body(
            dt,
            &p_wt,
            &v_wt,
            self.servo.theta,
            self.servo.omega,
            &r_wb,
            &body.omega,
        );
        self.servo.step(dt, servo_cmd, contact.shaft_torque);
        let before = self.rotors.speeds;
        self.rotors.step(dt, rotor_cmd);
        if let Some(v) = self.imu.vibration.as_mut() {
            let after = &self.rotors.speeds;
            v.advance(
                t,
                dt,
                &std::array::from_fn(|i| 0.5 * (before[i] + after[i])),
            );
        }
        let w = self.rotors.wrench();
        let f_rot_b = Vec3::new(w[0], w[1], w[2]);
        let tau_rot_b = Vec3::new(w[3], w[4], w[5]);
        let f_c_b = r_wb.transpose() * contact.force_w;
        let f_w = r_wb * f_rot_b + contact.force_w + v3(self.faults.wind) + gust
            - body.v * self.body_drag;
        // Servo torque about the tool axis (-x_B) reacts on the body along +x_B.
        let tau_b = tau_rot_b
            + self.p_bt.cross(&f_c_b)
            + Vec3::new(self.servo.torque, 0.0, 0.0)
            + r_wb.transpose() * contact.moment_w
            + v3(self.faults.torque);
        body.step(dt, &self.mass_props, &f_w, &tau_b, true);
        self.contact = contact;
        self.step += 1;
        contact
    }

    /// The crash rules: non-finite state, attitude beyond the limit, the TCP striking the wall
    /// too fast, a rotor disc reaching the wall, or a fly-away.
    pub fn crash(&self, cfg: &SimConfig) -> Option<String> {
        let body = &self.body;
        let ok = aeroscrew_onboard::math::all_finite(&body.p)
            && aeroscrew_onboard::math::all_finite(&body.v)
            && aeroscrew_onboard::math::all_finite(&body.omega);
        if !ok {
            return Some("non-finite vehicle state".into());
        }
        // The tilt, an arccosine, is taken only near the limit: 1e-9 above the limit's cosine
        // the tilt is below the limit by far more than any rounding. R_WB's (2, 2) alone; the
        // whole matrix only for the rotor-strike check below, near the wall.
        let r22 = body.rotation_zz();
        let limit = cfg.sim.crash_tilt_deg;
        let cos_limit = if limit.to_bits() == self.crash_tilt_deg.to_bits() {
            self.crash_tilt_cos
        } else {
            limit.to_radians().cos()
        };
        if !(r22 > cos_limit + 1e-9) {
            let tilt = r22.clamp(-1.0, 1.0).acos().to_degrees();
            if tilt > limit {
                return Some(format!("attitude {tilt:.0} deg beyond {limit} deg"));
            }
        }
        let c = &self.contact;
        if c.normal > 0.0 && c.approach_speed > cfg.sim.crash_impact_speed {
            return Some(format!(
                "TCP struck the wall at {:.2} m/s",
                c.approach_speed
            ));
        }
        // Each hub is within `hub_reach` of the centre of mass, and the plate frame is a rigid
        // transform: with the centre of mass farther than that (and 1 um) from the wall's plane,
        // no rotor disc can reach it.
        if !(self.wall.to_plate(&body.p).x > cfg.sim.prop_radius + self.hub_reach + 1e-6) {
            let r = body.rotation();
            for (i, h) in self.hubs.iter().enumerate() {
                if self.wall.to_plate(&(body.p + r * h)).x < cfg.sim.prop_radius {
                    return Some(format!("rotor {i} struck the wall"));
                }
            }
        }
        if (body.p - self.start).norm() > 5.0 {
            return Some("fly-away: more than 5 m from the start".into());
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::truth::Uncertainty;
    use aeroscrew_onboard::math::diag3;

    /// All spreads 0: the world is built from the onboard model itself (the very numbers, no
    /// arithmetic on them), and the model-error draw, on its own stream, leaves every other draw
    /// of the seed (IMU biases, mocap, servo and fault streams) exactly where it was.
    #[test]
    fn zero_spreads_fly_the_model_and_the_model_error_touches_no_other_stream() {
        let exact = SimConfig {
            uncertainty: Uncertainty::none(),
            ..SimConfig::default()
        };
        let a = World::new(&exact, 9, [0.01, 0.0], [0.0, 0.0]);
        let v = &exact.vehicle;
        assert_eq!(a.model_error, ModelError::default());
        assert_eq!(a.mass_props, MassProperties::new(v.mass, diag3(v.inertia)));
        assert_eq!(a.p_bt, v3(v.p_bt));
        assert_eq!(a.p_cb, Vec3::zeros());
        assert_eq!(a.body.p, a.p_wb());
        assert_eq!(a.rotors.effectiveness(), &v.rotors.effectiveness());
        assert!(a.imu.r_bi.is_none());
        assert_eq!(a.servo.params, exact.servo);
        for i in 0..ROTORS {
            assert_eq!(a.hubs[i], v.rotors.position(i));
        }

        let b = World::new(&SimConfig::default(), 9, [0.01, 0.0], [0.0, 0.0]);
        assert_ne!(b.model_error, ModelError::default());
        assert_ne!(b.mass_props, a.mass_props);
        assert_same_sensor_and_fault_draws(&a, &b);
        // B's origin starts where the model puts it, whatever the centre of mass.
        assert!((b.p_wb() - a.p_wb()).norm() < 1e-15);
    }

    /// The IMU's biases and the IMU, motion-capture, servo and fault streams of two worlds of
    /// one seed are the same draws.
    fn assert_same_sensor_and_fault_draws(a: &World, b: &World) {
        assert_eq!(a.imu.accel_bias, b.imu.accel_bias);
        assert_eq!(a.imu.gyro_bias, b.imu.gyro_bias);
        assert_eq!(a.rng_imu, b.rng_imu);
        assert_eq!(a.rng_mocap, b.rng_mocap);
        assert_eq!(a.rng_servo, b.rng_servo);
        assert_eq!(a.rng_fault, b.rng_fault);
    }

    /// The rotor vibration draws on its own stream: turning it off leaves every other draw of the
    /// seed where it was.
    #[test]
    fn the_vibration_touches_no_other_stream() {
        let mut loud = SimConfig::default();
        loud.imu.vibration_accel = 2.0;
        let on = World::new(&loud, 9, [0.01, 0.0], [0.0, 0.0]);
        let mut quiet = SimConfig::default();
        quiet.imu.vibration_accel = 0.0;
        let off = World::new(&quiet, 9, [0.01, 0.0], [0.0, 0.0]);
        assert!(on.imu.vibration.is_some() && off.imu.vibration.is_none());
        let (rms, _) = on.imu.vibration.as_ref().unwrap().hover_rms();
        assert!((rms - 2.0).abs() < 1e-12);
        assert_eq!(on.model_error, off.model_error);
        assert_same_sensor_and_fault_draws(&on, &off);
    }

    /// The plate's pose error is drawn within its spreads from a stream of its own, moves the
    /// plate and the hole drilled in it together, and leaves every other draw of the seed where
    /// it was; zero spreads put the plate exactly where the mission believes it.
    #[test]
    fn the_plate_error_moves_plate_and_hole_and_touches_no_other_stream() {
        // Zero spreads: no plate error.
        let mut exact = SimConfig::default();
        exact.wall = exact.wall.without_pose_error();
        let hole = [0.01, -0.02];
        let a = World::new(&exact, 9, hole, [0.0, 0.0]);
        assert_eq!(a.plate_error, PlateError::default());
        let c = exact.wall.plate_center;
        let believed = Vec3::new(exact.wall.x, c[0] + hole[0], c[1] + hole[1]);
        assert!((a.wall.hole_w() - believed).norm() < 1e-15);

        let mut cfg = SimConfig::default();
        cfg.wall.pose_error_x_m = 0.003;
        cfg.wall.pose_error_y_m = 0.002;
        cfg.wall.pose_error_z_m = 0.004;
        cfg.wall.pose_error_tilt_deg = 0.5;
        let mut seen = [0.0f64; 5];
        for seed in 0..200 {
            let b = World::new(&cfg, seed, hole, [0.0, 0.0]);
            let e = b.plate_error;
            let w = &cfg.wall;
            for (v, spread) in e.values().iter().zip([
                w.pose_error_x_m,
                w.pose_error_y_m,
                w.pose_error_z_m,
                w.pose_error_tilt_deg,
                w.pose_error_tilt_deg,
            ]) {
                assert!(v.abs() <= spread, "{e:?}");
            }
            for (s, v) in seen.iter_mut().zip(e.values()) {
                *s = s.max(v.abs());
            }
            // The hole is where the true plate puts it: its own offset rotated by the tilt
            // about the moved plate centre.
            let p = Vec3::new(w.x + e.x_m, c[0] + e.y_m, c[1] + e.z_m);
            let r = nalgebra::Rotation3::from_axis_angle(&Vec3::z_axis(), e.yaw_deg.to_radians())
                * nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), e.pitch_deg.to_radians());
            let expect = p + r * Vec3::new(0.0, hole[0], hole[1]);
            assert!((b.wall.hole_w() - expect).norm() < 1e-12);
            if seed == 9 {
                assert_eq!(a.model_error, b.model_error);
                assert_same_sensor_and_fault_draws(&a, &b);
            }
        }
        // Over 200 flights the draws span most of each spread (uniform: the largest of 200
        // is beyond 0.9 of the spread with probability 1 - 0.9^200).
        let w = &cfg.wall;
        for (s, spread) in seen.iter().zip([
            w.pose_error_x_m,
            w.pose_error_y_m,
            w.pose_error_z_m,
            w.pose_error_tilt_deg,
            w.pose_error_tilt_deg,
        ]) {
            assert!(*s > 0.9 * spread, "{seen:?}");
        }
    }
}
