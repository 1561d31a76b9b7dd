//! The pipeline's integration tests: synthetic observations stored in a database of their own,
//! judged and reprocessed.

mod quality;
mod reprocess;
mod stored;
mod synthetic;
