//! Mission logic: the aerial screwing state machine (Sec. IV-D, Fig. 4), the star-shaped search
//! pattern (Sec. VI-A) and the manipulator state machine (Sec. IV-E).

pub mod coverage;
pub mod external;
pub mod fsm;
pub mod manipulator;
pub mod prior;
pub mod search;
pub mod setdown;

pub use coverage::{CoverageMap, CoverageParams, CoverageSearch};
pub use fsm::{HoleTestKind, MissionParams, MissionState, Transition};
pub use manipulator::{ManipulatorFsm, ManipulatorParams, ManipulatorState};
pub use prior::{HolePrior, PriorKind};
pub use search::{SearchParams, SearchPattern};
pub use setdown::{SetDown, SetDownParams, SetDownPhase};
