//! The central store's integration tests: the sync and the network's view against a real
//! PostgreSQL server, and the daemon's background sync against servers that fail.

mod background;
// The station store's fixtures: observations written as the daemon writes them.
#[path = "../../../diflux-store/tests/it/support.rs"]
mod fixtures;
mod network;
mod sync;
