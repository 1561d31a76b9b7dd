//! One module per subcommand.

pub mod central;
pub mod check_config;
pub mod export;
pub mod import_magpy;
pub mod observe;
pub mod paper;
pub mod plot;
pub mod probe;
pub mod reduce;
pub mod report;
pub mod reprocess;
pub mod run;
#[cfg(feature = "simulator")]
pub mod sim;
pub mod status;
pub mod sync;
