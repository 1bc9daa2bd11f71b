//! Mission logic: the aerial screwing state machine (Sec. IV-D, Fig. 4), the star-shaped search
//! pattern (Sec. VI-A) and the manipulator state machine (Sec. IV-E).

pub mod external;
pub mod fsm;
pub mod manipulator;
pub mod search;

pub use fsm::{MissionParams, MissionState, Transition};
pub use manipulator::{ManipulatorFsm, ManipulatorParams, ManipulatorState};
pub use search::{SearchParams, SearchPattern};
