//! Pose control (Sec. IV-A), control allocation, and the admittance filter with force control and
//! wrench coupling (Sec. IV-C).

pub mod admittance;
pub mod allocation;
pub mod delay;
pub mod pose;

pub use admittance::{Admittance, AdmittanceParams};
pub use allocation::{Allocation, Allocator, RotorGeometry};
pub use pose::{PoseController, PoseGains};
