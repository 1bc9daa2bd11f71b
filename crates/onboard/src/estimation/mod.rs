//! State estimation: the pose EKF (Sec. III-C) and the hybrid wrench estimator (Sec. IV-B).

pub mod ekf;
pub mod wrench;

pub use ekf::{Ekf, EkfParams};
pub use wrench::{WrenchEstimator, WrenchParams};
