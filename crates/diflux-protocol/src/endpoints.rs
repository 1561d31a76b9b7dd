//! Where a set of devices is served.

use std::net::SocketAddr;
use std::path::PathBuf;

/// Where a set of devices is served: the RS-485 bus, the Modbus TCP server, the ASCII lines
/// and the Modbus unit ids. The simulator reports its own (`diflux_sim::DeviceTable`), and the
/// drivers' configuration for it is made from them.
#[derive(Debug, Clone, PartialEq)]
pub struct Endpoints {
    /// The RS-485 bus.
    pub rs485: PathBuf,
    /// The Modbus TCP server.
    pub tcp: SocketAddr,
    /// Inclinometer line.
    pub inclinometer: PathBuf,
    /// Fluxgate line.
    pub fluxgate: PathBuf,
    /// Mark detector line.
    pub mark: PathBuf,
    /// Scalar magnetometer line.
    pub scalar: PathBuf,
    /// Unit ids: azimuth motor, elevation motor, azimuth encoder, elevation encoder.
    pub units: [u8; 4],
}
