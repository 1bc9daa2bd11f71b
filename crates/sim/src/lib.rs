//! The simulated world for aerial screwing: rigid body, rotors, wall, plate, hole, thread,
//! screwdriver servo and sensors; the onboard software runs inside it unchanged.
#![warn(missing_docs)]

pub mod campaign;
pub mod config;
pub mod flight;
pub mod rigid_body;
pub mod rotors;
pub mod sensors;
pub mod servo;
pub mod wall;

pub use config::{ConfigError, SimConfig};
pub use flight::{FlightResult, FlightSpec, Outcome, fly};
