//! The store's integration tests: the database round trip, state transitions, queries and
//! reprocessing, on temporary files.

mod store;
mod support;
