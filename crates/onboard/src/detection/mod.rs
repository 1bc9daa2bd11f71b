//! Contact detection (Sec. V-A, Eqs. 14-18) and in-hole detection (Sec. V-B, Eqs. 19-21).
//!
//! Sign convention: every normalised indicator rises when its condition holds (contact, or tip
//! in the hole) and is clamped to [-1, 1] so a confidence stays bounded whatever the sensors say.
//! The paper's printed signs are not all consistent: as printed, Eq. (14) is negative when the wall
//! stops the TCP short of a desired position inside it, and Eq. (19) grows with lateral motion,
//! the opposite of what it indicates. We flip those two; Eqs. (15), (16) and (20) are as printed.

pub mod contact;
pub mod hole;
pub mod window;

pub use contact::{ContactDetector, ContactParams};
pub use hole::{HoleDetector, HoleParams};
pub use window::SlidingExtrema;

/// Samples the contact detector's window can hold (at 250 Hz, just over 1 s), and the most a
/// configured window of either detector may span (`OnboardParams::validate`); the hole
/// detector's holds [`hole::HOLE_WINDOW_CAPACITY`].
pub const WINDOW_CAPACITY: usize = 256;

/// Clamp an indicator to [-1, 1]; non-finite becomes 0 (no evidence either way).
#[inline]
pub(crate) fn indicator(x: f64) -> f64 {
    if x.is_finite() {
        x.clamp(-1.0, 1.0)
    } else {
        0.0
    }
}
