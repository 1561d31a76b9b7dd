//! One module per subcommand.

pub mod check_config;
pub mod observe;
pub mod paper;
pub mod probe;
pub mod reduce;
pub mod reprocess;
pub mod run;
pub mod sim;
pub mod status;
