//! The simulator's integration tests: its endpoints answer as docs/devices.md says, every
//! injected fault takes effect on the wire, a whole D/I set driven through the protocols agrees
//! with the truth, and a Modbus master nobody here wrote reads its registers.

mod described;
mod endpoints;
mod faults;
mod mbpoll;
mod observation;
mod support;
