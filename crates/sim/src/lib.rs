//! The simulated world for aerial screwing: rigid body, rotors, wall, plate, hole, thread,
//! screwdriver servo and sensors; the onboard software runs inside it unchanged.
#![warn(missing_docs)]
// `!(x > 0.0)` is deliberate: unlike `x <= 0.0` it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod bound;
pub mod campaign;
pub mod config;
pub mod env;
pub mod faults;
pub mod flight;
pub mod randomize;
pub mod records;
pub mod rigid_body;
pub mod robustness;
pub mod rotors;
pub mod sensors;
pub mod servo;
pub mod setup;
pub mod truth;
pub mod vibration;
pub mod wall;
pub mod world;

pub use config::{ConfigError, SimConfig};
pub use flight::{FlightResult, FlightSpec, Outcome, fly};
