//! The line devices' part of the `[devices]` section: the checks of their line-protocol
//! descriptions (each must compile and have the commands, fields and placeholders its device
//! kind needs, every problem named by its key under `<device>.profile.line`), and the
//! fluxgate's link, serial or TCP, with or without a SCPI voltmeter.

use std::net::SocketAddr;

use diflux_protocol::fluxgate::FluxgateProfile;
use diflux_protocol::line::{LineCodec, TemplateError};
use diflux_protocol::scpi::ScpiVoltmeter;
use diflux_protocol::serial::SerialSettings;
use diflux_toml::Issues;
use serde::{Deserialize, Serialize};

use super::resolve::{Claims, SerialDevice, check_backoff, nonzero, positive, resolve_profile};
use super::{FluxgateConfig, SerialTarget};
use crate::transport::BackoffConfig;

/// The fluxgate's key in `[devices]`.
const FLUXGATE: &str = "fluxgate";

/// The key of a line-protocol description in a device's profile.
pub(super) const LINE_KEY: &str = "line";

/// A line device behind a raw TCP socket.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LineTcpTarget {
    /// `ip:port` (no name lookup at run time).
    pub address: String,
    /// Reconnect policy after the connection is lost.
    #[serde(default)]
    pub backoff: BackoffConfig,
}

/// Where a line device is, after validation.
#[derive(Debug, Clone, PartialEq)]
pub enum LineAt {
    /// On a serial line of its own, with the line settings of its profile.
    Serial {
        /// The port and its reopen policy.
        target: SerialTarget,
        /// The line settings.
        settings: SerialSettings,
    },
    /// Behind a raw TCP socket.
    Tcp {
        /// The address.
        addr: SocketAddr,
        /// The reconnect policy.
        backoff: BackoffConfig,
    },
}

/// Where the fluxgate electronics are and how they are read.
#[derive(Debug, Clone, PartialEq)]
pub struct FluxgateAt {
    /// The link.
    pub link: LineAt,
    /// The SCPI voltmeter reading the electronics' analog output, if there is one.
    pub voltmeter: Option<ScpiVoltmeter>,
}

impl FluxgateConfig {
    /// Resolves the fluxgate: its link, its profile and, with a voltmeter, the sampling the
    /// voltmeter's integration time gives (which the station turns averaging times into
    /// sample counts with).
    pub(super) fn resolve(
        &self,
        claims: &mut Claims<'_>,
        issues: &mut Issues,
    ) -> Option<(FluxgateAt, FluxgateProfile)> {
        let key = format!("{FLUXGATE}.profile");
        super::resolve::check_repeats(issues, &format!("{FLUXGATE}.repeats"), self.repeats);
        let (link, mut profile) = self.link(claims, issues)?;
        match &self.scpi {
            Some(v) => match v.validate() {
                Err((field, reason)) => {
                    issues.push(format!("{FLUXGATE}.scpi.{field}"), reason);
                    return None;
                }
                Ok(()) => {
                    // The voltmeter's settings are the one owner of the sampling.
                    profile.sample_rate_hz = v.sample_rate_hz();
                    profile.max_samples = v.max_samples;
                    profile.range_nt = v.range_v * v.scale_nt_per_v.abs();
                }
            },
            None => check_line(&key, profile.codec(), issues),
        }
        positive(issues, &format!("{key}.range_nt"), profile.range_nt);
        positive(
            issues,
            &format!("{key}.sample_rate_hz"),
            profile.sample_rate_hz,
        );
        if profile.max_samples == 0 {
            issues.push(format!("{key}.max_samples"), "must be > 0");
        }
        if self.probe_samples == 0 || self.probe_samples > profile.max_samples {
            issues.push(
                format!("{FLUXGATE}.probe_samples"),
                format!("must be 1..={}", profile.max_samples),
            );
        }
        let at = FluxgateAt {
            link,
            voltmeter: self.scpi.clone(),
        };
        Some((at, profile))
    }

    /// Resolves the fluxgate's profile and its link: the serial line (taking its port) or the
    /// TCP address.
    fn link(
        &self,
        claims: &mut Claims<'_>,
        issues: &mut Issues,
    ) -> Option<(LineAt, FluxgateProfile)> {
        match (&self.serial, &self.tcp) {
            (Some(serial), None) => {
                let line = SerialDevice::new(FLUXGATE, serial, &self.profile, self.timeout_ms);
                let profile =
                    claims.serial_device(issues, &line, |p: &mut FluxgateProfile| &mut p.serial)?;
                let link = LineAt::Serial {
                    target: serial.clone(),
                    settings: profile.serial,
                };
                Some((link, profile))
            }
            (None, Some(tcp)) => {
                nonzero(issues, &format!("{FLUXGATE}.timeout_ms"), self.timeout_ms);
                check_backoff(&format!("{FLUXGATE}.tcp.backoff"), &tcp.backoff, issues);
                let key = format!("{FLUXGATE}.profile");
                let profile = resolve_profile::<FluxgateProfile>(&key, &self.profile, issues);
                let addr = match tcp.address.parse::<SocketAddr>() {
                    Ok(addr) => addr,
                    Err(e) => {
                        issues.push(
                            format!("{FLUXGATE}.tcp.address"),
                            format!("\"{}\" is not ip:port ({e})", tcp.address),
                        );
                        return None;
                    }
                };
                let link = LineAt::Tcp {
                    addr,
                    backoff: tcp.backoff,
                };
                Some((link, profile?))
            }
            (None, None) => {
                issues.push(FLUXGATE, "needs a transport: `serial` or `tcp`");
                None
            }
            (Some(_), Some(_)) => {
                issues.push(FLUXGATE, "has both `serial` and `tcp`; choose one");
                None
            }
        }
    }
}

/// Records the problem of a device's line description, if any, under its profile's key.
pub(super) fn check_line(
    profile_key: &str,
    codec: Result<LineCodec, TemplateError>,
    issues: &mut Issues,
) {
    match codec {
        Err(e) => issues.push(format!("{profile_key}.{LINE_KEY}.{}", e.key), e.reason),
        // The line transports end a line at its LF.
        Ok(c) if !c.protocol().framing.terminator.ends_with('\n') => issues.push(
            format!("{profile_key}.{LINE_KEY}.framing.terminator"),
            "must end with a line feed (\"\\n\" or \"\\r\\n\")",
        ),
        Ok(_) => {}
    }
}
