//! Manipulator state machine, Sec. IV-E: Idle -> Turning -> Tightened -> Idle.
//!
//! In Turning the servo runs in current control with a speed limit; the current limit is set
//! proportional to the tightening torque, so it is only reached once the screw head seats. When
//! the current stays at the limit for `hold_s` without rotation, the screw is Tightened.

use serde::{Deserialize, Serialize};

/// Manipulator parameters (servo: Dynamixel XM540-W150, Sec. VI-A).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ManipulatorParams {
    /// Desired tightening torque, N m. Sec. VI-A: about 0.5 N m.
    pub tightening_torque: f64,
    /// Output torque per ampere of the servo, N m/A. Default 1.66: the XM540-W150's 7.3 N m stall
    /// torque at 4.4 A (12 V).
    pub torque_constant: f64,
    /// Speed limit in Turning, rad/s. Not in the paper; default 1.25 rad/s (12 rpm): the 4.8 turns
    /// of the 12 mm thread then take the 24 s the paper's screwing phase lasts (Fig. 6, 48-72 s).
    pub speed_limit: f64,
    /// Fraction of the current limit that counts as "at the limit". Default 0.9.
    pub current_fraction: f64,
    /// Time at the current limit without rotation before Tightened, s. Not in the paper; default 0.5.
    pub hold_s: f64,
    /// Rotation below which the shaft counts as not turning over `hold_s`, rad. Default 0.05.
    pub still_rad: f64,
}

impl Default for ManipulatorParams {
    fn default() -> Self {
        Self {
            tightening_torque: 0.5,
            torque_constant: 1.66,
            speed_limit: 1.25,
            current_fraction: 0.9,
            hold_s: 0.5,
            still_rad: 0.05,
        }
    }
}

impl ManipulatorParams {
    /// The current limit for the tightening torque, A.
    pub fn current_limit(&self) -> f64 {
        self.tightening_torque / self.torque_constant
    }
}

/// States of Sec. IV-E.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ManipulatorState {
    /// Servo off.
    #[default]
    Idle,
    /// Current-limited, speed-limited turning.
    Turning,
    /// Current held at the limit without rotation: reported to the mission, then Idle.
    Tightened,
}

/// Command to the servo.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ServoCommand {
    /// Torque enabled.
    pub enabled: bool,
    /// Goal velocity (the speed limit), rad/s.
    pub velocity: f64,
    /// Current limit, A.
    pub current_limit: f64,
}

/// Servo readings (what the Dynamixel reports).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ServoFeedback {
    /// Present current, A.
    pub current: f64,
    /// Present position, rad (multi-turn).
    pub position: f64,
}

/// The manipulator state machine.
#[derive(Clone, Debug)]
pub struct ManipulatorFsm {
    params: ManipulatorParams,
    state: ManipulatorState,
    hold: f64,
    hold_start_pos: f64,
    start_pos: f64,
}

impl ManipulatorFsm {
    /// Idle.
    pub fn new(params: ManipulatorParams) -> Self {
        Self {
            params,
            state: ManipulatorState::Idle,
            hold: 0.0,
            hold_start_pos: 0.0,
            start_pos: 0.0,
        }
    }

    /// State.
    pub fn state(&self) -> ManipulatorState {
        self.state
    }

    /// Start command from the mission: Idle -> Turning.
    pub fn start(&mut self, fb: &ServoFeedback) {
        if self.state == ManipulatorState::Idle {
            self.state = ManipulatorState::Turning;
            self.hold = 0.0;
            self.start_pos = fb.position;
        }
    }

    /// Stop command: back to Idle.
    pub fn stop(&mut self) {
        self.state = ManipulatorState::Idle;
        self.hold = 0.0;
    }

    /// Shaft rotation since the start command, rad.
    pub fn turned(&self, fb: &ServoFeedback) -> f64 {
        fb.position - self.start_pos
    }

    /// One step; returns the servo command and whether the screw was just reported Tightened.
    pub fn step(&mut self, dt: f64, fb: &ServoFeedback) -> (ServoCommand, bool) {
        let p = &self.params;
        let mut tightened = false;
        match self.state {
            ManipulatorState::Idle => {}
            ManipulatorState::Turning => {
                let at_limit = fb.current.is_finite()
                    && fb.current.abs() >= p.current_fraction * p.current_limit();
                if at_limit {
                    if self.hold == 0.0 {
                        self.hold_start_pos = fb.position;
                    }
                    self.hold += dt;
                    if libm::fabs(fb.position - self.hold_start_pos) > p.still_rad {
                        // Still turning: the current peak was not a seated head.
                        self.hold = 0.0;
                    } else if self.hold >= p.hold_s {
                        self.state = ManipulatorState::Tightened;
                    }
                } else {
                    self.hold = 0.0;
                }
            }
            ManipulatorState::Tightened => {
                tightened = true;
                self.state = ManipulatorState::Idle;
            }
        }
        let cmd = match self.state {
            ManipulatorState::Turning => ServoCommand {
                enabled: true,
                velocity: p.speed_limit,
                current_limit: p.current_limit(),
            },
            // Tightened holds the torque one more step, then Idle releases it.
            ManipulatorState::Tightened => ServoCommand {
                enabled: true,
                velocity: 0.0,
                current_limit: p.current_limit(),
            },
            ManipulatorState::Idle => ServoCommand::default(),
        };
        (cmd, tightened)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tightens_only_when_current_held_without_rotation() {
        let mut m = ManipulatorFsm::new(ManipulatorParams::default());
        let lim = ManipulatorParams::default().current_limit();
        m.start(&ServoFeedback {
            current: 0.0,
            position: 0.0,
        });
        // High current while still turning (a tight spot in the thread): no.
        let mut pos = 0.0;
        for _ in 0..250 {
            pos += 2.0 * 0.004;
            let (_, t) = m.step(
                0.004,
                &ServoFeedback {
                    current: lim,
                    position: pos,
                },
            );
            assert!(!t);
        }
        // Current at the limit, shaft still: Tightened after 0.5 s.
        let mut steps = 0;
        loop {
            steps += 1;
            let (_, t) = m.step(
                0.004,
                &ServoFeedback {
                    current: lim,
                    position: pos,
                },
            );
            if t {
                break;
            }
            assert!(steps < 200);
        }
        assert!((steps as f64 * 0.004 - 0.5).abs() < 0.02);
        assert_eq!(m.state(), ManipulatorState::Idle);
    }
}
