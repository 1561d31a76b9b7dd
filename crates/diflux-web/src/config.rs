//! The `[http]` section: where the daemon serves its metrics and status page. The section is
//! absent by default (nothing is served); present, it serves on the loopback interface
//! unless `listen` names another address.

use std::net::SocketAddr;

use diflux_toml::{ConfigError, Section};
use serde::{Deserialize, Deserializer};

/// The key of the section in the daemon's configuration file.
pub const SECTION: &str = "http";

/// The address served when the section gives none: this machine only, the port Prometheus
/// exporters of this kind commonly use.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:9464";

/// The `[http]` section, parsed and checked.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HttpConfig {
    /// The address and port to listen on (`IP:PORT`; port 0 lets the system choose).
    #[serde(deserialize_with = "listen_address")]
    pub listen: SocketAddr,
}

impl Default for HttpConfig {
    fn default() -> Self {
        HttpConfig {
            listen: DEFAULT_LISTEN.parse().expect("the default address parses"),
        }
    }
}

impl HttpConfig {
    /// Parses the section; a bad address is an issue at `http.listen` with its line.
    pub fn from_section(section: &Section<'_, '_>) -> Result<Self, ConfigError> {
        section.parse()
    }

    /// Tells whether only this machine can reach the address (127.0.0.0/8 or ::1).
    pub fn is_loopback(&self) -> bool {
        self.listen.ip().is_loopback()
    }
}

fn listen_address<'de, D: Deserializer<'de>>(deserializer: D) -> Result<SocketAddr, D::Error> {
    let text = String::deserialize(deserializer)?;
    text.parse().map_err(|_| {
        serde::de::Error::custom(format!(
            "{text:?} is not an address and port: write IP:PORT, e.g. \"127.0.0.1:9464\" \
             (this machine only) or \"0.0.0.0:9464\" (every interface)"
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_toml::Document;

    fn parse(text: &str) -> Result<HttpConfig, ConfigError> {
        let document = Document::parse(text).unwrap();
        HttpConfig::from_section(&document.section(SECTION).unwrap())
    }

    #[test]
    fn an_empty_section_serves_on_the_loopback_interface() {
        let config = parse("[http]\n").unwrap();
        assert_eq!(config.listen.to_string(), DEFAULT_LISTEN);
        assert!(config.is_loopback());
        let exposed = parse("[http]\nlisten = \"0.0.0.0:9100\"\n").unwrap();
        assert!(!exposed.is_loopback());
        assert!(
            parse("[http]\nlisten = \"[::1]:0\"\n")
                .unwrap()
                .is_loopback()
        );
    }

    #[test]
    fn a_bad_address_names_its_key_and_line() {
        let error =
            parse("[station]\nname = \"x\"\n\n[http]\nlisten = \"localhost\"\n").unwrap_err();
        let text = error.to_string();
        assert!(
            text.starts_with("http.listen: \"localhost\" is not an address"),
            "{text}"
        );
        assert!(text.ends_with("(line 5, column 10)"), "{text}");
        let error = parse("[http]\nport = 9464\n").unwrap_err();
        assert_eq!(error.paths(), ["http.port"]);
        assert!(
            error.to_string().contains("unknown field `port`"),
            "{error}"
        );
    }
}
