//! One module per subcommand.

pub mod check_config;
pub mod export;
pub mod import_magpy;
pub mod paper;
pub mod plot;
pub mod probe;
pub mod reduce;
pub mod report;
pub mod sim;
