//! The drivers against the simulated instrument over pseudo-terminals and loopback TCP:
//! normal operation, every injected fault, and the simulator's registers read by mbpoll.

mod faults;
mod line_peers;
mod mbpoll;
mod normal;
mod pymodbus;
mod rtu_peer;
mod support;
