//! Onboard flight software for autonomous aerial screwing with a fully actuated hexacopter.
//!
//! Implements the method of Schuster et al., "Automated Aerial Screwing with a Fully Actuated
//! Aerial Manipulator" (equation and table numbers below are the paper's). The crate is
//! `#![no_std]` and allocation-free so it can be carried to a flight computer: every buffer is a
//! fixed-size array, every unit is a `Params` (defaults from the paper), a state, and a `step`.
//!
//! It sees only what the real vehicle sees ([`Inputs`]): IMU samples, motion-capture poses, the
//! screwdriver's current and position, and the mission definition. It never sees the simulator's
//! truth. Data flow, one [`Autopilot::step`] per control period:
//!
//! ```text
//! IMU + mocap -> estimation::Ekf -> estimation::WrenchEstimator -> detection::{contact, hole}
//!   -> mission::ScrewingFsm (+ mission::SearchPattern, mission::ManipulatorFsm)
//!   -> control::Admittance (force control, coupling) -> control::PoseController
//!   -> control::Allocator -> rotor speed commands
//! ```
//!
//! Frames (Fig. 2): W world (z up), B body, T tool centre point (screw tip), H target/hole frame
//! parallel to W with x pointing out of the wall. `p_WB` is B's origin in W, `R_WB` rotates B
//! vectors into W, `p_HT` is the TCP in H. SI units throughout.
#![no_std]
#![warn(missing_docs)]
#![forbid(unsafe_code)]
// `!(x > 0.0)` is deliberate throughout: unlike `x <= 0.0` it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::nonminimal_bool)]

#[cfg(test)]
extern crate std;

pub mod autopilot;
pub mod calibration;
pub mod control;
pub mod detection;
pub mod estimation;
pub mod math;
pub mod mission;
pub mod params;

pub use autopilot::{
    Autopilot, ImuSample, Inputs, MocapSample, Outputs, ServoCommand, ServoFeedback,
};
pub use mission::external::MAX_SEARCH_VELOCITY;
pub use mission::fsm::MissionState;
pub use params::{OnboardParams, ParamError};
