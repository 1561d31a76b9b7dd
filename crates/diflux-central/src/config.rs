//! The `[central]` section of the station's configuration: where the network's central store
//! is, the PostgreSQL role the station logs in as, the file its password is in, how the link
//! is encrypted, and how the sync sends its backlog.

use std::path::{Path, PathBuf};
use std::time::Duration;

use diflux_toml::{ConfigError, Section};
use serde::Deserialize;
use sqlx::postgres::{PgConnectOptions, PgSslMode};

use crate::CentralError;

/// The configuration file's key of the section.
pub const SECTION: &str = "central";

/// Items (observations, attempts, results) one transaction sends when the section does not
/// say.
pub const DEFAULT_BATCH_SIZE: u32 = 50;

/// Seconds a sync after an observation may take when the section does not say.
pub const DEFAULT_TIMEOUT_S: f64 = 120.0;

/// Largest batch: a batch is one transaction, and its readings go in one statement.
pub const MAX_BATCH_SIZE: u32 = 1000;

/// How the link to the central store is encrypted, as PostgreSQL's `sslmode` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TlsMode {
    /// No TLS (a unix socket, or a link that is protected otherwise).
    Disable,
    /// TLS, without checking the server's certificate.
    Require,
    /// TLS, with the server's certificate signed by a trusted authority.
    VerifyCa,
    /// TLS, with the certificate signed by a trusted authority and naming the host.
    VerifyFull,
}

impl TlsMode {
    fn ssl_mode(self) -> PgSslMode {
        match self {
            TlsMode::Disable => PgSslMode::Disable,
            TlsMode::Require => PgSslMode::Require,
            TlsMode::VerifyCa => PgSslMode::VerifyCa,
            TlsMode::VerifyFull => PgSslMode::VerifyFull,
        }
    }
}

fn default_port() -> u16 {
    5432
}

fn default_dbname() -> String {
    "diflux".into()
}

fn default_tls() -> TlsMode {
    TlsMode::VerifyFull
}

fn default_batch_size() -> u32 {
    DEFAULT_BATCH_SIZE
}

fn default_timeout_s() -> f64 {
    DEFAULT_TIMEOUT_S
}

/// The `[central]` section: the server, the station's role and password file, TLS, and the
/// sync's batch size and time limit. The password itself is never in the configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CentralConfig {
    /// Host name or address of the PostgreSQL server, or the directory of its unix socket
    /// (a path starting with `/`).
    pub host: String,
    /// Its TCP port.
    #[serde(default = "default_port")]
    pub port: u16,
    /// The database of the central store.
    #[serde(default = "default_dbname")]
    pub dbname: String,
    /// The station's PostgreSQL role, registered for this station in the central store.
    pub role: String,
    /// The file holding the role's password (its first line; readable by the daemon only).
    pub password_file: PathBuf,
    /// How the link is encrypted; `verify-full` unless the section says otherwise.
    #[serde(default = "default_tls")]
    pub tls: TlsMode,
    /// The certificate authority (PEM) that signed the server's certificate, when it is not one
    /// of the public authorities.
    #[serde(default)]
    pub ca_file: Option<PathBuf>,
    /// Items (observations with everything they hold, attempts, later results) one
    /// transaction sends.
    #[serde(default = "default_batch_size")]
    pub batch_size: u32,
    /// Seconds a sync after an observation may take before it is given up (the next one
    /// sends the rest).
    #[serde(default = "default_timeout_s")]
    pub timeout_s: f64,
}

impl CentralConfig {
    /// Reads the `[central]` section of a parsed configuration file and checks its values;
    /// every problem is returned, each with its key path and line.
    pub fn from_section(section: &Section<'_, '_>) -> Result<CentralConfig, ConfigError> {
        section.parse_and_check(|c: &CentralConfig, issues| {
            for (key, reason) in c.problems() {
                issues.push(key, reason);
            }
        })
    }

    /// Every value out of range, as (key, reason).
    fn problems(&self) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        if self.host.trim().is_empty() {
            out.push(("host", "is empty: name the central store's server".into()));
        }
        if self.port == 0 {
            out.push(("port", "must be between 1 and 65535".into()));
        }
        if self.dbname.trim().is_empty() {
            out.push(("dbname", "is empty".into()));
        }
        if self.role.trim().is_empty() || self.role.len() > 63 {
            out.push((
                "role",
                format!(
                    "{:?} is not a PostgreSQL role name (1 to 63 bytes)",
                    self.role
                ),
            ));
        }
        if self.password_file.as_os_str().is_empty() {
            out.push(("password_file", "is empty".into()));
        }
        if self.ca_file.is_some() && self.tls == TlsMode::Disable {
            out.push((
                "ca_file",
                "is set, but tls = \"disable\" checks no certificate".into(),
            ));
        }
        if !(1..=MAX_BATCH_SIZE).contains(&self.batch_size) {
            out.push((
                "batch_size",
                format!(
                    "{} is out of range: 1 to {MAX_BATCH_SIZE} items per transaction",
                    self.batch_size
                ),
            ));
        }
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0 && self.timeout_s <= 86_400.0) {
            out.push((
                "timeout_s",
                format!(
                    "{} is out of range: more than 0 and at most 86400 seconds",
                    self.timeout_s
                ),
            ));
        }
        out
    }

    /// The time limit of a sync after an observation.
    pub fn timeout(&self) -> Duration {
        Duration::from_secs_f64(self.timeout_s)
    }

    /// Where the sync connects, for messages: `role@host:port/dbname`.
    pub fn server(&self) -> String {
        if self.host.starts_with('/') {
            format!("{}@{}/{}", self.role, self.host, self.dbname)
        } else {
            format!("{}@{}:{}/{}", self.role, self.host, self.port, self.dbname)
        }
    }

    /// The connection options, with the password read from [`CentralConfig::password_file`].
    pub fn connect_options(&self) -> Result<PgConnectOptions, CentralError> {
        let password = read_password(&self.password_file)?;
        let mut options = PgConnectOptions::new_without_pgpass()
            .username(&self.role)
            .password(&password)
            .database(&self.dbname)
            .port(self.port)
            .ssl_mode(self.tls.ssl_mode())
            .application_name("difluxd sync");
        options = if self.host.starts_with('/') {
            options.socket(&self.host)
        } else {
            options.host(&self.host)
        };
        if let Some(ca) = &self.ca_file {
            if !ca.is_file() {
                return Err(CentralError::CaFile {
                    path: ca.clone(),
                    reason: "no such file".into(),
                });
            }
            options = options.ssl_root_cert(ca);
        }
        Ok(options)
    }
}

/// The first line of the password file, refusing a file that others may read.
pub fn read_password(path: &Path) -> Result<String, CentralError> {
    let err = |reason: String| CentralError::PasswordFile {
        path: path.to_path_buf(),
        reason,
    };
    let meta = std::fs::metadata(path).map_err(|e| err(e.to_string()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = meta.permissions().mode();
        if mode & 0o007 != 0 {
            return Err(err(format!(
                "others may read it (mode {:o}): chmod o-rwx it",
                mode & 0o777
            )));
        }
    }
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let password = text.lines().next().unwrap_or("").trim_end_matches('\r');
    if password.is_empty() {
        return Err(err("its first line is empty".into()));
    }
    Ok(password.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use diflux_toml::Document;

    const STATION: &str = "[station]\nname = \"x\"\n";

    fn parse(text: &str) -> Option<Result<CentralConfig, ConfigError>> {
        let doc = Document::parse(text).unwrap();
        doc.section(SECTION)
            .map(|section| CentralConfig::from_section(&section))
    }

    #[test]
    fn a_file_without_the_section_has_none() {
        assert!(parse(STATION).is_none());
    }

    #[test]
    fn defaults_fill_the_optional_keys() {
        let text = format!(
            "{STATION}[central]\nhost = \"central.example.org\"\nrole = \"station_ngk\"\n\
             password_file = \"/etc/difluxd/central.password\"\n"
        );
        let c = parse(&text).unwrap().unwrap();
        assert_eq!(
            (c.port, c.dbname.as_str(), c.tls, c.batch_size, c.timeout_s),
            (5432, "diflux", TlsMode::VerifyFull, 50, 120.0)
        );
        assert_eq!(c.ca_file, None);
        assert_eq!(c.server(), "station_ngk@central.example.org:5432/diflux");
    }

    #[test]
    fn every_bad_value_is_reported_with_its_key_and_line() {
        let text = format!(
            "{STATION}[central]\nhost = \"\"\nrole = \"r\"\npassword_file = \"p\"\n\
             tls = \"disable\"\nca_file = \"ca.pem\"\nbatch_size = 0\ntimeout_s = -1.0\n"
        );
        let e = parse(&text).unwrap().unwrap_err();
        assert_eq!(
            e.paths(),
            [
                "central.host",
                "central.ca_file",
                "central.batch_size",
                "central.timeout_s"
            ]
        );
        let shown = e.to_string();
        for line in [
            "central.host: is empty: name the central store's server (line 4",
            "central.ca_file: is set, but tls = \"disable\" checks no certificate (line 8",
            "central.batch_size: 0 is out of range: 1 to 1000 items per transaction (line 9",
            "central.timeout_s: -1 is out of range: more than 0 and at most 86400 seconds \
             (line 10",
        ] {
            assert!(shown.contains(line), "{line} in {shown}");
        }
    }

    #[test]
    fn unknown_keys_and_a_password_in_the_file_are_refused() {
        let text = format!(
            "{STATION}[central]\nhost = \"h\"\nrole = \"r\"\npassword_file = \"p\"\n\
             password = \"secret\"\n"
        );
        let e = parse(&text).unwrap().unwrap_err().to_string();
        assert!(
            e.contains("unknown field `password`") && e.contains("line 7"),
            "{e}"
        );
        let text = format!("{STATION}[central]\nhost = \"h\"\nrole = \"r\"\ntls = \"maybe\"\n");
        let e = parse(&text).unwrap().unwrap_err().to_string();
        assert!(e.contains("unknown variant `maybe`"), "{e}");
    }

    #[test]
    fn the_password_file_must_be_private_and_not_empty() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("password");
        std::fs::write(&path, "s3cret\nignored\n").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(read_password(&path).unwrap(), "s3cret");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = read_password(&path).unwrap_err().to_string();
        assert!(e.contains("others may read it (mode 644)"), "{e}");
        std::fs::write(&path, "\n").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        let e = read_password(&path).unwrap_err().to_string();
        assert!(e.contains("first line is empty"), "{e}");
        let e = read_password(&dir.path().join("missing"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing"), "{e}");
    }
}
