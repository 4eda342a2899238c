//! One file per subcommand: its arguments and the work behind it.

pub mod bench;
pub mod faults;
pub mod fuzz;
pub mod linearize;
pub mod montecarlo;
pub mod replay;
pub mod report;
pub mod run;
pub mod stability;
pub mod transmissibility;
