//! The simulator's registers read with Debian's mbpoll.
