//! The screwdriver: a Dynamixel XM540-W150-class servo on a shaft along the body's -x axis with
//! the socket at the TCP. The servo runs its own velocity loop with a current limit (its
//! "velocity control with current limit" mode); its torque reacts on the body.

use aeroscrew_onboard::ServoCommand;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Servo parameters (truth). Not in the paper beyond the servo's type.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServoParams {
    /// Output-side inertia of rotor (through the 152:1 gear), shaft and socket, kg m^2. Default 5e-3.
    pub inertia: f64,
    /// Viscous friction at the output, N m s/rad. Default 0.02.
    pub viscous: f64,
    /// Gain of the servo's internal velocity loop, N m/(rad/s). Default 2.
    pub velocity_gain: f64,
    /// Output torque per ampere, N m/A. Default 1.66 (7.3 N m stall at 4.4 A).
    pub torque_constant: f64,
    /// Current reading noise (1 sigma), A. Default 0.005.
    pub current_noise: f64,
}

impl Default for ServoParams {
    fn default() -> Self {
        Self {
            inertia: 5e-3,
            viscous: 0.02,
            velocity_gain: 2.0,
            torque_constant: 1.66,
            current_noise: 0.005,
        }
    }
}

/// Servo state.
#[derive(Clone, Debug, Default)]
pub struct Servo {
    /// Parameters.
    pub params: ServoParams,
    /// Shaft angle relative to the body, rad.
    pub theta: f64,
    /// Shaft rate, rad/s.
    pub omega: f64,
    /// Motor torque at the output, N m.
    pub torque: f64,
}

impl Servo {
    /// A servo at rest.
    pub fn new(params: ServoParams) -> Self {
        Self {
            params,
            ..Self::default()
        }
    }

    /// Advance under the command and the load torque from the screw (opposing rotation).
    pub fn step(&mut self, dt: f64, cmd: &ServoCommand, load: f64) {
        let p = &self.params;
        self.torque = if cmd.enabled && cmd.current_limit.is_finite() && cmd.velocity.is_finite() {
            let lim = p.torque_constant * cmd.current_limit.abs();
            (p.velocity_gain * (cmd.velocity - self.omega)).clamp(-lim, lim)
        } else {
            0.0
        };
        let acc = (self.torque - load - p.viscous * self.omega) / p.inertia;
        self.omega += acc * dt;
        self.theta += self.omega * dt;
    }

    /// The current the servo reports, A.
    pub fn current_reading(&self, rng: &mut impl Rng) -> f64 {
        let n: f64 = rng.sample(StandardNormal);
        self.torque / self.params.torque_constant + n * self.params.current_noise
    }
}
