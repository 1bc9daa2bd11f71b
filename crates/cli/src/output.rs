//! Atomic output: write to a temporary file beside the target, then rename, so an interrupted
//! run never leaves a half-written file under the final name. The functions live in the sim
//! crate's `records`, which `merge` and the Python package write through too.

pub use aeroscrew_sim::records::{temp_path, write_atomic};
