//! The simulated world of `flight::fly`, stepped from outside so that the benches can time one
//! physics step and snapshot the onboard software mid-mission. It mirrors the loop of
//! `crates/sim/src/flight.rs` without faults, logging, crash checks or statistics.
#![allow(dead_code)]

use aeroscrew_onboard::control::allocation::ROTORS;
use aeroscrew_onboard::math::{Vec3, diag3, v3};
use aeroscrew_onboard::{
    Autopilot, ImuSample, Inputs, MissionState, MocapSample, ServoCommand, ServoFeedback,
};
use aeroscrew_sim::SimConfig;
use aeroscrew_sim::rigid_body::{MassProperties, RigidBody};
use aeroscrew_sim::rotors::Rotors;
use aeroscrew_sim::sensors::{Imu, Mocap};
use aeroscrew_sim::servo::Servo;
use aeroscrew_sim::wall::Wall;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Truth of one flight: body, rotors, wall, servo and sensors.
#[derive(Clone)]
pub struct World {
    pub dt: f64,
    pub substeps: u64,
    pub step: u64,
    pub body: RigidBody,
    mass_props: MassProperties,
    p_bt: Vec3,
    body_drag: f64,
    pub rotors: Rotors,
    pub wall: Wall,
    pub servo: Servo,
    imu: Imu,
    mocap: Mocap,
    rng_imu: ChaCha8Rng,
    rng_mocap: ChaCha8Rng,
    rng_servo: ChaCha8Rng,
    pending_imu: Option<ImuSample>,
    pending_mocap: Option<MocapSample>,
}

impl World {
    /// The world of `fly` for `cfg`, `seed` and the true `hole`, at the start of the mission.
    pub fn new(cfg: &SimConfig, seed: u64, hole: [f64; 2]) -> Self {
        let veh = &cfg.vehicle;
        let geometry = veh.rotors;
        let hover_speed = (veh.mass * aeroscrew_onboard::params::GRAVITY
            / (6.0 * geometry.tilt_deg.to_radians().cos() * geometry.thrust_coefficient))
            .sqrt();
        let p_bt = v3(veh.p_bt);
        let start = cfg.mission.expected_hole;
        let start_tcp = Vec3::new(
            cfg.mission.wall_x + cfg.mission.home_distance,
            cfg.mission.plate_center[0] + start[0],
            cfg.mission.plate_center[1] + start[1],
        );
        let mut rng_imu = rng_for(seed, 2);
        let imu = Imu::new(cfg.imu, &mut rng_imu);
        let dt = cfg.sim.dt;
        Self {
            dt,
            substeps: (1.0 / (cfg.onboard.rate_hz.0 * dt)).round().max(1.0) as u64,
            step: 0,
            body: RigidBody::at_rest(start_tcp - p_bt),
            mass_props: MassProperties::new(veh.mass, diag3(veh.inertia)),
            p_bt,
            body_drag: cfg.sim.body_drag,
            rotors: Rotors::new(geometry, veh.rotor_time_constant, hover_speed),
            wall: Wall::new(cfg.wall, cfg.screw, hole),
            servo: Servo::new(cfg.servo),
            imu,
            mocap: Mocap::new(cfg.mocap),
            rng_imu,
            rng_mocap: rng_for(seed, 3),
            rng_servo: rng_for(seed, 4),
            pending_imu: None,
            pending_mocap: None,
        }
    }

    /// Present time, s.
    pub fn t(&self) -> f64 {
        self.step as f64 * self.dt
    }

    /// Sensors sample the present truth; on a control step, the onboard software's inputs.
    pub fn sense(&mut self) -> Option<Inputs> {
        let t = self.t();
        self.imu.sample(t, &self.body, &mut self.rng_imu);
        self.mocap.sample(t, &self.body, false, &mut self.rng_mocap);
        if let Some(s) = self.imu.deliver(t) {
            self.pending_imu = Some(s);
        }
        if let Some(s) = self.mocap.deliver(t) {
            self.pending_mocap = Some(s);
        }
        self.step.is_multiple_of(self.substeps).then(|| Inputs {
            t,
            imu: self.pending_imu.take(),
            mocap: self.pending_mocap.take(),
            servo: ServoFeedback {
                current: self.servo.current_reading(&mut self.rng_servo),
                position: self.servo.theta,
            },
        })
    }

    /// One physics step under the given commands: wall contact, servo, rotors, rigid body.
    pub fn physics(&mut self, rotor_cmd: &[f64; ROTORS], servo_cmd: &ServoCommand) {
        let dt = self.dt;
        let body = &mut self.body;
        let r_wb = body.rotation();
        let p_wt = body.p + r_wb * self.p_bt;
        let v_wt = body.v + r_wb * body.omega.cross(&self.p_bt);
        let contact = self
            .wall
            .step(dt, &p_wt, &v_wt, self.servo.theta, self.servo.omega);
        self.servo.step(dt, servo_cmd, contact.shaft_torque);
        self.rotors.step(dt, rotor_cmd);
        let w = self.rotors.wrench();
        let f_rot_b = Vec3::new(w[0], w[1], w[2]);
        let tau_rot_b = Vec3::new(w[3], w[4], w[5]);
        let f_c_b = r_wb.transpose() * contact.force_w;
        let f_w = r_wb * f_rot_b + contact.force_w - body.v * self.body_drag;
        let tau_b = tau_rot_b + self.p_bt.cross(&f_c_b) + Vec3::new(self.servo.torque, 0.0, 0.0);
        body.step(dt, &self.mass_props, &f_w, &tau_b, true);
        self.step += 1;
    }
}

/// The world and the onboard software flown together (closed loop), as in `fly`.
#[derive(Clone)]
pub struct Flight {
    pub world: World,
    pub autopilot: Autopilot,
    pub rotor_cmd: [f64; ROTORS],
    pub servo_cmd: ServoCommand,
}

impl Flight {
    pub fn new(cfg: &SimConfig, seed: u64, hole: [f64; 2]) -> Self {
        let world = World::new(cfg, seed, hole);
        let autopilot = Autopilot::new(cfg.onboard_params()).expect("valid default parameters");
        let rotor_cmd = world.rotors.speeds;
        Self {
            world,
            autopilot,
            rotor_cmd,
            servo_cmd: ServoCommand::default(),
        }
    }

    /// One world step, with the onboard step when one is due; the inputs it was given.
    pub fn step(&mut self) -> Option<Inputs> {
        let inputs = self.world.sense();
        if let Some(inp) = inputs {
            let out = self.autopilot.step(&inp);
            self.rotor_cmd = out.rotor_speeds;
            self.servo_cmd = out.servo;
        }
        self.world.physics(&self.rotor_cmd, &self.servo_cmd);
        inputs
    }

    /// Fly until `after` s past the first entry into `state` (panics if it never comes).
    pub fn fly_into(&mut self, state: MissionState, after: f64) {
        let mut entered = None;
        loop {
            self.step();
            let t = self.world.t();
            if entered.is_none() && self.autopilot.state() == state {
                entered = Some(t);
            }
            if let Some(t0) = entered
                && t - t0 >= after
            {
                return;
            }
            assert!(t < 120.0, "never reached {state:?}");
        }
    }
}

/// A flight snapshot mid-search (in contact, the search pattern running) with the next
/// `seconds` of onboard inputs recorded, and the rotor commands the autopilot returned for them.
pub struct MidSearch {
    pub flight: Flight,
    pub inputs: Vec<Inputs>,
    pub rotor_cmds: Vec<[f64; ROTORS]>,
}

pub fn mid_search(seconds: f64) -> MidSearch {
    let cfg = SimConfig::default();
    // A hole 2.5 cm from the expected one: the search runs for several seconds.
    let mut flight = Flight::new(&cfg, 1, [0.025, 0.0]);
    flight.fly_into(MissionState::SearchPattern, 1.0);
    let snapshot = flight.clone();
    let mut inputs = Vec::new();
    let mut rotor_cmds = Vec::new();
    let steps = (seconds / flight.world.dt).round() as usize;
    for _ in 0..steps {
        if let Some(inp) = flight.step() {
            inputs.push(inp);
        }
        rotor_cmds.push(flight.rotor_cmd);
    }
    assert_eq!(
        flight.autopilot.state(),
        MissionState::SearchPattern,
        "the recorded stretch must stay in the search"
    );
    MidSearch {
        flight: snapshot,
        inputs,
        rotor_cmds,
    }
}
