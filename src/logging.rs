//! Where log records go: readable text on stderr, or structured records straight to the
//! systemd journal (`logging.format`), filtered by `logging.level` unless `RUST_LOG` is set.

use diflux_config::{LogFormat, Logging};
use tracing_subscriber::EnvFilter;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;

/// The filter: `RUST_LOG` when set (a one-off override on the command line), else `level`.
fn filter(level: &str) -> EnvFilter {
    EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(level))
}

/// Readable text on stderr, coloured only on a terminal; never a panic when stderr is gone.
fn text_layer<S>() -> impl tracing_subscriber::Layer<S>
where
    S: tracing::Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
{
    tracing_subscriber::fmt::layer()
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr)
        // A record that cannot be written (stderr closed by its reader) is dropped: reporting
        // that on the same stderr would panic in the middle of an observation.
        .log_internal_errors(false)
}

/// Logging of the commands that have no configuration: text, warnings and errors only.
pub fn init_default() {
    let _ = tracing_subscriber::registry()
        .with(filter("warn"))
        .with(text_layer())
        .try_init();
}

/// Logging as `logging` says. When it asks for the journal and the journal's socket cannot
/// be reached (no systemd on the machine, or a sandbox without it), the records go to stderr
/// as text instead, the first of them a warning that says so: losing the log silently would
/// hide every later problem.
pub fn init(logging: &Logging) {
    let journal_stream = std::env::var("JOURNAL_STREAM").ok();
    if !wants_journal(logging.format, journal_stream.as_deref(), stderr_id()) {
        let _ = tracing_subscriber::registry()
            .with(filter(&logging.level))
            .with(text_layer())
            .try_init();
        return;
    }
    match tracing_journald::layer() {
        Ok(journal) => {
            let _ = tracing_subscriber::registry()
                .with(filter(&logging.level))
                .with(journal.with_syslog_identifier("difluxd".into()))
                .try_init();
        }
        Err(e) => {
            let _ = tracing_subscriber::registry()
                .with(filter(&logging.level))
                .with(text_layer())
                .try_init();
            tracing::warn!(
                "logging.format = {:?}: the systemd journal cannot be reached ({e}); \
                 logging to stderr as text instead",
                format_name(logging.format)
            );
        }
    }
}

fn format_name(format: LogFormat) -> &'static str {
    match format {
        LogFormat::Auto => "auto",
        LogFormat::Text => "text",
        LogFormat::Journald => "journald",
    }
}

/// Whether `format` sends the records to the journal. `auto` does when systemd connected
/// stderr to the journal: it then names stderr's device and inode in `JOURNAL_STREAM`
/// (`journal_stream`), which must be those of stderr as it is now (`stderr`), not of a stream
/// inherited by a child that redirected its stderr elsewhere.
fn wants_journal(
    format: LogFormat,
    journal_stream: Option<&str>,
    stderr: Option<(u64, u64)>,
) -> bool {
    match format {
        LogFormat::Text => false,
        LogFormat::Journald => true,
        LogFormat::Auto => {
            let named = journal_stream.and_then(|s| {
                let (dev, ino) = s.trim().split_once(':')?;
                Some((dev.parse::<u64>().ok()?, ino.parse::<u64>().ok()?))
            });
            named.is_some() && named == stderr
        }
    }
}

/// Device and inode of the process's stderr.
fn stderr_id() -> Option<(u64, u64)> {
    use std::os::fd::AsFd;
    use std::os::unix::fs::MetadataExt;
    let fd = std::io::stderr().as_fd().try_clone_to_owned().ok()?;
    let meta = std::fs::File::from(fd).metadata().ok()?;
    Some((meta.dev(), meta.ino()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_means_the_journal_only_when_stderr_is_the_journal_stream() {
        let here = Some((64769, 123456));
        assert!(wants_journal(LogFormat::Auto, Some("64769:123456"), here));
        assert!(!wants_journal(LogFormat::Auto, Some("64769:999"), here));
        assert!(!wants_journal(LogFormat::Auto, None, here));
        assert!(!wants_journal(LogFormat::Auto, Some("garbage"), here));
        assert!(!wants_journal(LogFormat::Auto, Some("64769:123456"), None));
        assert!(wants_journal(LogFormat::Journald, None, None));
        assert!(!wants_journal(LogFormat::Text, Some("64769:123456"), here));
    }
}
