//! The store's integration tests: the database round trip, state transitions, queries and
//! reprocessing, stable ids, on temporary files.

mod stable_ids;
mod store;
mod support;
