//! The simulated variometer's IAGA-2002 one-second files. Pure functions spell out the exact
//! layout (every line 70 characters plus CR LF), and a writer appends seconds to daily files.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use diflux_protocol::civil;

use crate::config::{Orientation, VariometerConfig};

/// The value IAGA-2002 uses for a missing sample.
pub const MISSING: f64 = 99_999.0;

/// Returns one header line: the label in columns 2-24, the value from column 25 and `|` in
/// column 70.
pub fn header_line(label: &str, value: &str) -> String {
    format!(" {label:<23}{value:<45}|\r\n")
}

/// Returns one comment line ` # text`, padded so that `|` is in column 70.
pub fn comment_line(text: &str) -> String {
    format!(" # {text:<66}|\r\n")
}

/// Returns the letters of the four columns.
pub fn components(orientation: Orientation) -> &'static str {
    match orientation {
        Orientation::Hez => "HEZF",
        Orientation::Xyz => "XYZF",
    }
}

/// Returns the file header, the comment lines and the column header.
pub fn header(cfg: &VariometerConfig) -> String {
    let comps = components(cfg.orientation);
    let mut s = String::new();
    for (label, value) in [
        ("Format", "IAGA-2002".to_string()),
        ("Source of Data", "diflux-sim".to_string()),
        ("Station Name", cfg.station_name.clone()),
        ("IAGA Code", cfg.iaga_code.to_uppercase()),
        ("Geodetic Latitude", format!("{:.3}", cfg.latitude_deg)),
        (
            "Geodetic Longitude",
            format!("{:.3}", cfg.longitude_deg.rem_euclid(360.0)),
        ),
        ("Elevation", format!("{:.0}", cfg.elevation_m)),
        ("Reported", comps.to_string()),
        ("Sensor Orientation", comps[..3].to_string()),
        ("Digital Sampling", "0.1 second".to_string()),
        ("Data Interval Type", "1-second (instantaneous)".to_string()),
        ("Data Type", "variation".to_string()),
    ] {
        s.push_str(&header_line(label, &value));
    }
    s.push_str(&comment_line(
        "Simulated variometer; its baselines are in truth.json.",
    ));
    s.push_str(&comment_line(
        "F is the scalar magnetometer at its own pier.",
    ));
    let code = cfg.iaga_code.to_uppercase();
    let c: Vec<String> = comps.chars().map(|ch| format!("{code}{ch}")).collect();
    s.push_str(&format!(
        "DATE       TIME         DOY     {:<10}{:<10}{:<10}{:<7}|\r\n",
        c[0], c[1], c[2], c[3]
    ));
    s
}

/// Returns one data line: `YYYY-MM-DD HH:MM:SS.sss DDD` and four values in 1X,F9.2 (a NaN is
/// written as missing).
pub fn data_line(unix_ms: i64, values: [f64; 4]) -> String {
    let t = civil::utc_datetime(unix_ms);
    let mut s = format!(
        "{:04}-{:02}-{:02} {:02}:{:02}:{:02}.{:03} {:03}   ",
        t.year(),
        t.month(),
        t.day(),
        t.hour(),
        t.minute(),
        t.second(),
        t.millisecond(),
        t.day_of_year()
    );
    for v in values {
        let v = if v.is_finite() && v.abs() < 88_888.0 {
            v
        } else {
            MISSING
        };
        s.push_str(&format!(" {v:9.2}"));
    }
    s.push_str("\r\n");
    s
}

/// Returns the time (Unix ms) of the last data line of a file's text.
fn last_time(text: &str) -> Option<i64> {
    let l = text
        .lines()
        .rev()
        .find(|l| l.len() >= 23 && l.as_bytes()[0].is_ascii_digit())?;
    let n = |r: std::ops::Range<usize>| l.get(r)?.parse::<u32>().ok();
    civil::unix_ms_of_fields(
        n(0..4)?,
        n(5..7)?,
        n(8..10)?,
        n(11..13)?,
        n(14..16)?,
        n(17..19)?,
        n(20..23)?,
    )
}

/// Returns the name of the day's file, e.g. `sim20261212vsec.sec`.
pub fn file_name(code: &str, unix_ms: i64) -> String {
    let t = civil::utc_datetime(unix_ms);
    format!(
        "{}{:04}{:02}{:02}vsec.sec",
        code.to_lowercase(),
        t.year(),
        t.month(),
        t.day()
    )
}

/// Appends one-second lines to the day's file, starting a new file at each UTC midnight.
pub struct IagaWriter {
    dir: PathBuf,
    cfg: VariometerConfig,
    day: i64,
    out: Option<BufWriter<File>>,
    /// The last second (Unix ms) that the open file already holds.
    written_until: i64,
}

impl IagaWriter {
    /// Creates a writer into `dir`, creating the directory if it is missing.
    pub fn new(dir: &Path, cfg: VariometerConfig) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            cfg,
            day: i64::MIN,
            out: None,
            written_until: i64::MIN,
        })
    }

    /// Writes the line of second `unix_ms` (a multiple of 1000), opening the day's file (with
    /// its header) when needed. Seconds must come in increasing order; a second the file
    /// already holds (a restart on the same day) is skipped, so the file stays monotonic.
    ///
    /// After a failed write (a full disk) the file is opened anew at the next one: a line cut
    /// short is cut off, and the seconds the file holds are not written twice.
    pub fn write(&mut self, unix_ms: i64, values: [f64; 4]) -> std::io::Result<()> {
        self.try_write(unix_ms, values).inspect_err(|_| {
            self.out = None;
            self.day = i64::MIN;
        })
    }

    fn try_write(&mut self, unix_ms: i64, values: [f64; 4]) -> std::io::Result<()> {
        let day = unix_ms.div_euclid(86_400_000);
        if day != self.day || self.out.is_none() {
            self.flush()?;
            let path = self.dir.join(file_name(&self.cfg.iaga_code, unix_ms));
            self.written_until = match std::fs::read_to_string(&path) {
                Ok(text) => {
                    let whole = cut_to_last_line(&path, &text)?;
                    last_time(whole).unwrap_or(i64::MIN)
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => i64::MIN,
                Err(e) => return Err(e),
            };
            let exists = path.exists();
            let f = OpenOptions::new().create(true).append(true).open(&path)?;
            let mut w = BufWriter::new(f);
            if !exists {
                w.write_all(header(&self.cfg).as_bytes())?;
            }
            self.out = Some(w);
            self.day = day;
        }
        if unix_ms <= self.written_until {
            return Ok(());
        }
        let w = self.out.as_mut().expect("file opened above");
        w.write_all(data_line(unix_ms, values).as_bytes())
    }

    /// Flushes buffered lines to the file. After a failed flush (a full disk) the file is
    /// opened anew at the next write, as after a failed write: the lines that did not reach
    /// it are lost, as a logger's are on a full disk, and a line cut short is cut off.
    pub fn flush(&mut self) -> std::io::Result<()> {
        let Some(w) = self.out.as_mut() else {
            return Ok(());
        };
        w.flush().inspect_err(|_| {
            self.out = None;
            self.day = i64::MIN;
        })
    }

    /// Returns the path of the file that holds `unix_ms`.
    pub fn path_for(&self, unix_ms: i64) -> PathBuf {
        self.dir.join(file_name(&self.cfg.iaga_code, unix_ms))
    }
}

/// Writes the day's record from its midnight `midnight_ms` on, as the station's data logger
/// kept it while nobody was looking: every second up to the one `until_ms` returns, asked
/// again after each pass so that a clock running on while the lines are written is caught up
/// with too, and never past the day's last second. The lines go to a file of their own that
/// then replaces the day's file at once, so that whoever reads the directory meanwhile sees
/// the older file or the whole new one, never half a day. Returns the first second (Unix
/// ms) not written.
pub fn backfill_day(
    dir: &Path,
    cfg: &VariometerConfig,
    midnight_ms: i64,
    mut until_ms: impl FnMut() -> i64,
    mut sample: impl FnMut(i64) -> [f64; 4],
) -> std::io::Result<i64> {
    let path = dir.join(file_name(&cfg.iaga_code, midnight_ms));
    let part = path.with_extension("sec.part");
    let written = (|| {
        let mut w = BufWriter::new(File::create(&part)?);
        w.write_all(header(cfg).as_bytes())?;
        let last_second = midnight_ms + 86_399_000;
        let mut next = midnight_ms;
        loop {
            let until = until_ms().min(last_second);
            if next > until {
                break;
            }
            while next <= until {
                w.write_all(data_line(next, sample(next)).as_bytes())?;
                next += 1000;
            }
        }
        w.into_inner().map_err(|e| e.into_error())?.sync_data()?;
        std::fs::rename(&part, &path)?;
        Ok(next)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&part);
    }
    written
}

/// Cuts a line that a failed write left unfinished off the end of the file at `path`, whose
/// text is `text`; returns the text that remains.
fn cut_to_last_line<'a>(path: &Path, text: &'a str) -> std::io::Result<&'a str> {
    if text.is_empty() || text.ends_with('\n') {
        return Ok(text);
    }
    let keep = text.rfind('\n').map_or(0, |i| i + 1);
    OpenOptions::new()
        .write(true)
        .open(path)?
        .set_len(keep as u64)?;
    Ok(&text[..keep])
}

#[cfg(test)]
mod tests {
    use super::*;

    const DAY: i64 = 1_797_033_600_000; // 2026-12-12

    #[test]
    fn a_line_cut_short_by_a_full_disk_is_cut_off_and_written_again() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = VariometerConfig::default();
        let mut w = IagaWriter::new(dir.path(), cfg.clone()).unwrap();
        let v = [220.0, 297.0, -67.0, 50_000.0];
        for s in 0..3 {
            w.write(DAY + s * 1000, v).unwrap();
        }
        w.flush().unwrap();
        drop(w);
        // A full disk took the end of the next line.
        let path = dir.path().join(file_name(&cfg.iaga_code, DAY));
        let line = data_line(DAY + 3000, v);
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(&line.as_bytes()[..20]).unwrap();
        drop(f);
        let mut w = IagaWriter::new(dir.path(), cfg).unwrap();
        for s in 2..5 {
            w.write(DAY + s * 1000, v).unwrap();
        }
        w.flush().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let data: Vec<&str> = text.lines().filter(|l| l.starts_with("2026")).collect();
        assert_eq!(data.len(), 5, "{text}");
        assert_eq!(
            format!("{}\r\n", data[3]),
            line,
            "the cut line is whole again"
        );
    }

    #[test]
    fn header_lines_are_70_characters() {
        let h = header(&VariometerConfig::default());
        let lines: Vec<&str> = h.split_inclusive("\r\n").collect();
        assert_eq!(lines.len(), 15);
        for l in &lines {
            assert_eq!(l.len(), 72, "{l:?}");
            assert_eq!(&l[69..], "|\r\n", "{l:?}");
        }
        assert_eq!(
            lines[0],
            " Format                 IAGA-2002                                    |\r\n"
        );
        assert_eq!(
            lines[14],
            "DATE       TIME         DOY     SIMH      SIME      SIMZ      SIMF   |\r\n"
        );
        assert!(lines[3].starts_with(" IAGA Code              SIM "));
    }

    #[test]
    fn xyz_header_names_its_components() {
        let cfg = VariometerConfig {
            orientation: Orientation::Xyz,
            iaga_code: "abc".into(),
            ..VariometerConfig::default()
        };
        let h = header(&cfg);
        assert!(h.contains(" Reported               XYZF "));
        assert!(h.contains(" Sensor Orientation     XYZ "));
        assert!(h.contains("DOY     ABCX      ABCY      ABCZ      ABCF   |\r\n"));
        assert_eq!(file_name("abc", 0), "abc19700101vsec.sec");
    }

    #[test]
    fn data_lines_match_the_layout() {
        let l = data_line(DAY + 1000, [220.04, 297.6, -67.76, 50_001.234]);
        assert_eq!(
            l,
            "2026-12-12 00:00:01.000 346       220.04    297.60    -67.76  50001.23\r\n"
        );
        assert_eq!(l.len(), 72);
        let m = data_line(DAY, [f64::NAN, 1.0, 2.0, 3.0]);
        assert_eq!(&m[27..40], "     99999.00");
        assert_eq!(file_name("SIM", DAY + 5), "sim20261212vsec.sec");
    }

    #[test]
    fn writer_starts_a_file_per_day() {
        let dir = std::env::temp_dir().join(format!("diflux-iaga-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut w = IagaWriter::new(&dir, VariometerConfig::default()).unwrap();
        w.write(DAY - 1000, [1.0; 4]).unwrap();
        w.write(DAY, [2.0; 4]).unwrap();
        w.write(DAY + 1000, [3.0; 4]).unwrap();
        w.flush().unwrap();
        let prev = std::fs::read_to_string(dir.join("sim20261211vsec.sec")).unwrap();
        let cur = std::fs::read_to_string(dir.join("sim20261212vsec.sec")).unwrap();
        assert_eq!(prev.lines().count(), 16);
        assert_eq!(cur.lines().count(), 17);
        assert!(cur.ends_with(
            "2026-12-12 00:00:01.000 346         3.00      3.00      3.00      3.00\r\n"
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
