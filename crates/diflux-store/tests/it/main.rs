//! The store's integration tests: the database round trip, state transitions, queries and
//! reprocessing, opening, the journal and stable ids, on temporary files.

mod journal;
mod opening;
mod stable_ids;
mod store;
mod support;
