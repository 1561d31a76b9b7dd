//! The store's integration tests: the database round trip, state transitions, queries and
//! reprocessing, opening and the journal, on temporary files.

mod journal;
mod opening;
mod store;
mod support;
