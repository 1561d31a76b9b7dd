//! MagPy's DI text format: parsing, every error class, and the cross-check against MagPy's own
//! results for its public test files (copies in `tests/data/magpy`, see its `SOURCE.md`).

mod common;

use diflux_formats::file_pattern::FilePattern;
use diflux_formats::magpy::{self, ImportError, ImportOptions, MarkFace};
use diflux_formats::variometer::{
    GapLimits, VarioValues, Variometer, VariometerConfig, VariometerError, VariometerSource,
};
use diflux_model::angles::DEG;
use diflux_model::{Field, Method, Position, Reduction, reduce};

fn vario(iaga: &str) -> Variometer {
    Variometer::new(VariometerConfig {
        dir: common::variometer_dir().to_path_buf(),
        pattern: FilePattern::parse("{IAGA}%Y%m%dvsec.sec").unwrap(),
        iaga: iaga.into(),
        gaps: GapLimits {
            vector_s: 5.0,
            scalar_s: 30.0,
        },
    })
}

fn di_text(file: &str) -> String {
    std::fs::read_to_string(common::magpy_dir().join("difiles").join(file)).unwrap()
}

/// MagPy's variometer assumption for these files: the X, Y, Z columns taken as H, E, Z
/// (its default, whatever the letters; the files' own `Sensor Orientation` is HDZ). The
/// import itself goes by the letters, so the tests relabel the columns to compare.
struct AsMagpyTookIt(Variometer);

impl VariometerSource for AsMagpyTookIt {
    fn vector_at(&mut self, t: jiff::Timestamp) -> Result<VarioValues, VariometerError> {
        let v = self.0.vector_at(t)?;
        assert_eq!(v.elements, ['X', 'Y', 'Z']);
        Ok(VarioValues {
            elements: ['H', 'E', 'Z'],
            orientation: diflux_model::Orientation::Hez,
            vector: v.vector,
        })
    }
    fn scalar_at(&mut self, t: jiff::Timestamp) -> Result<Option<f64>, VariometerError> {
        self.0.scalar_at(t)
    }
}

fn magpy_vario(iaga: &str) -> AsMagpyTookIt {
    AsMagpyTookIt(vario(iaga))
}

/// MagPy reduces D, I, S0, δ·H and ε·Z with the scale value 1 and reports the scale value
/// beside them: compare without the scale reading.
fn magpy_options() -> ImportOptions {
    ImportOptions {
        scale_reading: false,
        ..ImportOptions::default()
    }
}

/// Our values in MagPy's terms: D, I, F at the time of the first reading (MagPy's
/// `determinationindex` 0), S0 and ε·Z of each half, δ·H; ε·Z with MagPy's sign.
struct Compared {
    d: f64,
    i: f64,
    f: f64,
    s0_d: f64,
    dh: f64,
    ez_d: f64,
    s0_i: f64,
    ez_i: f64,
}

fn import_and_reduce(file: &str, iaga: &str) -> (Reduction, Compared) {
    let di = magpy::parse(&di_text(file), file).unwrap();
    let mut v = magpy_vario(iaga);
    let (set, _) = magpy::to_set_file(&di, &mut v, &magpy_options()).unwrap();
    let rs = set.to_reading_set().unwrap();
    let r = reduce(&rs, Method::Exact).unwrap();
    let first = rs.readings[0].variometer.unwrap();
    let f0 = Field::from_vector(&r.baseline.unwrap().field_vector(first));
    let c = Compared {
        d: f0.declination / DEG,
        i: f0.inclination / DEG,
        f: f0.intensity,
        s0_d: r.d_half.sensor_offset_nt,
        dh: r.delta_h_nt,
        ez_d: -r.d_half.epsilon_z_nt,
        s0_i: r.i_half.sensor_offset_nt,
        ez_i: -r.i_half.epsilon_z_nt,
    };
    (r, c)
}

fn wrap180(x: f64) -> f64 {
    (x + 180.0).rem_euclid(360.0) - 180.0
}

/// Compares with MagPy's figures; `tol` is in arcseconds for D and I, in nT for the rest.
fn check(name: &str, c: &Compared, expected: [f64; 8], tol: [f64; 8]) {
    let ours = [c.d, c.i, c.f, c.s0_d, c.dh, c.ez_d, c.s0_i, c.ez_i];
    let names = ["D", "I", "F", "S0 D", "dH", "eZ D", "S0 I", "eZ I"];
    let mut failures = Vec::new();
    for k in 0..8 {
        // Angles in arcseconds: 0.04° would be 144″ and hide real differences.
        let diff = match k {
            0 => wrap180(ours[k] - expected[k]) * 3600.0,
            1 => (ours[k] - expected[k]) * 3600.0,
            _ => ours[k] - expected[k],
        };
        let unit = if k < 2 { "″" } else { " nT" };
        println!(
            "{name} {:>5}: ours {:>12.5}  MagPy {:>12.5}  diff {:+.3}{unit}",
            names[k], ours[k], expected[k], diff
        );
        if diff.abs() > tol[k] {
            failures.push(format!("{}: {diff:+.5} (tolerance {})", names[k], tol[k]));
        }
    }
    assert!(failures.is_empty(), "{name}: {failures:?}");
}

const MAGPY_TOL: f64 = 0.04;

#[test]
fn nxy_matches_magpy() {
    let (r, c) = import_and_reduce("2015-02-04_19-02-00_2_NXY.txt", "NXY");
    assert_eq!(
        r.positions,
        [
            Position::D1,
            Position::D1,
            Position::D2,
            Position::D2,
            Position::D3,
            Position::D3,
            Position::D4,
            Position::D4,
            Position::I1,
            Position::I1,
            Position::I2,
            Position::I2,
            Position::I4,
            Position::I4,
            Position::I3,
            Position::I3
        ]
    );
    // ε·Z of this high-latitude set (H = 4116 nT, ε·Z/H = 2.3 %) differs from MagPy's by
    // 0.09 and 0.08 nT: see docs/formats.md, "Where the results differ".
    // D and I in arcseconds, the rest in nT.
    let tol = [
        1.5, 0.5, MAGPY_TOL, MAGPY_TOL, MAGPY_TOL, 0.1, MAGPY_TOL, 0.1,
    ];
    check(
        "NXY",
        &c,
        [
            311.27127, 85.80933, 56326.961, 16.815, -19.762, -93.382, 15.972, -93.267,
        ],
        tol,
    );
    assert!(r.residual_rms_nt.unwrap() < 1.0);
}

#[test]
fn sxy_matches_magpy() {
    let (r, c) = import_and_reduce("2020-03-03_18-17-00_A_SXY.txt", "SXY");
    check(
        "SXY",
        &c,
        [
            15.68170, -57.19036, 37820.98, 5.123, 3.826, 0.778, 6.046, 1.916,
        ],
        // I: MagPy takes the I readings as exactly in the magnetic meridian; SXY's are 0.57°
        // off it, worth +4.6″ of I (docs/formats.md).
        [
            0.5, 5.0, MAGPY_TOL, MAGPY_TOL, MAGPY_TOL, MAGPY_TOL, MAGPY_TOL, MAGPY_TOL,
        ],
    );
    assert!(r.residual_rms_nt.unwrap() < 1.0);
}

#[test]
fn null_technique_variant_agrees_with_the_residual_set() {
    // Same set read at the nulls: D, I, F as the residual set; S0 as MagPy found for it,
    // which the S0-as-residual file records (15.791 nT D half, 14.109 nT I half).
    let (_, c) = import_and_reduce("2015-02-04_19-02-01_2_NXY.txt", "NXY");
    let (_, full) = import_and_reduce("2015-02-04_19-02-00_2_NXY.txt", "NXY");
    println!(
        "null: D {:.5} I {:.5} F {:.3} S0 D {:.3} S0 I {:.3}",
        c.d, c.i, c.f, c.s0_d, c.s0_i
    );
    assert!(wrap180(c.d - 311.27127).abs() < 0.05, "D {}", c.d);
    assert!((c.i - full.i).abs() < 0.01, "I {} vs {}", c.i, full.i);
    assert!((c.s0_d - 15.791).abs() < 0.1, "S0 D {}", c.s0_d);
    assert!((c.s0_i - 14.109).abs() < MAGPY_TOL, "S0 I {}", c.s0_i);
}

#[test]
fn s0_as_residual_variants_give_zero_offset() {
    for (file, iaga) in [
        ("2015-02-04_19-02-02_2_NXY.txt", "NXY"),
        ("2020-03-03_18-17-01_A_SXY.txt", "SXY"),
    ] {
        let (r, c) = import_and_reduce(file, iaga);
        println!("{file}: S0 D {:.4} S0 I {:.4}", c.s0_d, c.s0_i);
        assert!(c.s0_d.abs() < 0.1, "{file}: S0 D {}", c.s0_d);
        assert!(c.s0_i.abs() < 0.1, "{file}: S0 I {}", c.s0_i);
        assert!(r.sensor_offset_nt.abs() < 0.1);
    }
}

#[test]
fn the_mark_face_rule_decides_only_the_sense_of_d() {
    let file = "2015-02-04_19-02-00_2_NXY.txt";
    let di = magpy::parse(&di_text(file), file).unwrap();
    let mut v = magpy_vario("NXY");
    let mut results = Vec::new();
    for face in [MarkFace::FirstPair, MarkFace::SecondPair] {
        let opts = ImportOptions {
            mark_face: face,
            ..magpy_options()
        };
        let (set, report) = magpy::to_set_file(&di, &mut v, &opts).unwrap();
        assert_eq!(report.mark_face, face);
        results.push(reduce(&set.to_reading_set().unwrap(), Method::Exact).unwrap());
    }
    let dd = wrap180((results[0].field.declination - results[1].field.declination) / DEG);
    assert!((dd.abs() - 180.0).abs() < 0.01, "faces differ by {dd}°");
    assert!((results[0].field.inclination - results[1].field.inclination).abs() < 1e-6);
    assert!((results[0].d_half.sensor_offset_nt - results[1].d_half.sensor_offset_nt).abs() < 0.01);
}

#[test]
fn the_residual_sign_reverses_the_field() {
    // With S = −residual every reading is read the other way round: the first D readings
    // point west, and the fit is the same with the field reversed.
    let file = "2020-03-03_18-17-00_A_SXY.txt";
    let di = magpy::parse(&di_text(file), file).unwrap();
    let mut v = magpy_vario("SXY");
    let opts = ImportOptions {
        residual_sign: -1.0,
        mark_face: MarkFace::FirstPair,
        ..magpy_options()
    };
    let (set, _) = magpy::to_set_file(&di, &mut v, &opts).unwrap();
    let labels: Vec<_> = set
        .readings
        .iter()
        .map(|r| r.position.clone().unwrap())
        .collect();
    assert_eq!(&labels[..2], ["D2", "D2"]);
    let r = reduce(&set.to_reading_set().unwrap(), Method::Exact).unwrap();
    // The reversed field: D + 180°, −I, −S0.
    assert!(
        (r.field.inclination / DEG - 57.1879).abs() < 0.01,
        "I {}",
        r.field.inclination / DEG
    );
    assert!(wrap180(r.field.declination / DEG - 195.684).abs() < 0.01);
    assert!((r.d_half.sensor_offset_nt + 5.123).abs() < 0.01);
}

#[test]
fn parsed_file_has_every_section() {
    let file = "2015-02-04_19-02-00_2_NXY.txt";
    let di = magpy::parse(&di_text(file), file).unwrap();
    assert_eq!(di.unit, magpy::AngleUnit::Gon);
    assert_eq!(di.azimuth_mark, 122.3519);
    assert_eq!(di.delta_f_nt, Some(-0.8));
    assert_eq!(di.mark[2], 207.7137);
    assert_eq!(di.positions.len(), 17);
    assert_eq!(di.positions[16].residual, 178.2);
    assert_eq!(di.positions[0].line, 15);
    assert_eq!(di.ppm.len(), 5);
    assert_eq!(di.header_value("Pillar"), Some("2"));
    assert_eq!(di.header_value("Observer"), Some(""));
    let sxy = magpy::parse(&di_text("2020-03-03_18-17-00_A_SXY.txt"), "s").unwrap();
    assert_eq!(sxy.unit, magpy::AngleUnit::Deg);
    assert!(sxy.ppm.is_empty());
    assert_eq!(sxy.delta_f_nt, None);
}

fn parse_err(text: &str) -> magpy::ParseError {
    magpy::parse(text, "bad.txt").unwrap_err()
}

fn good() -> String {
    di_text("2015-02-04_19-02-00_2_NXY.txt")
}

#[test]
fn every_parse_error_names_file_line_and_reason() {
    let g = good();
    // One replacement in the good text per broken rule: (from, to, line, reason); line 0
    // is an error of the whole file, whose line is not checked.
    let edits = [
        ("Miren:\n", "Mirren:\n", 12, "expected a \"#\" header line"),
        ("207.7131  7.7206", "207.7131", 13, "eight mark readings"),
        ("7.7215", "7.72x5", 13, "mark reading 2"),
        ("130.3222  100  1.8", "130.3222  100", 16, "found 3 fields"),
        (
            "2015-02-04_19:02:30",
            "2015-02-04 19:02:30",
            16,
            "found 5 fields",
        ),
        ("2015-02-04_19:02:30", "2015-02-31_19:02:30", 16, "date"),
        ("2015-02-04_19:02:30", "2015-02-04_25:02:30", 16, "time"),
        (
            "332.7773  100  1.2",
            "332.7773  1OO  1.2",
            17,
            "vertical angle",
        ),
        ("332.7773  100  1.2", "332.7773  100  nan", 17, "residual"),
        ("56327.9", "5632.79", 34, "outside 10000-100000"),
        ("PPM:\n", "", 32, "found 2 fields"),
        ("Positions:\n", "PPM:\nPositions:\n", 14, "out of place"),
        ("Result:\n", "", 37, "section \"Result:\" is missing"),
        (
            "# Abs-TheoUnit: gon\n",
            "# Abs-TheoUnit: mil\n",
            0,
            "neither \"deg\" nor \"gon\"",
        ),
        ("# Abs-TheoUnit: gon\n", "", 0, "angle unit is not known"),
        ("# Abs-AzimuthMark: 122.3519\n", "", 0, "mark's azimuth"),
    ];
    let mut cases: Vec<(String, usize, &str)> = edits
        .into_iter()
        .map(|(from, to, line, reason)| (g.replace(from, to), line, reason))
        .collect();
    cases.push((
        g.replace("2015-02-04_19:17:00  200  104.9447  178.2\n", "")
            .replace("2015-02-04_19:16:30  200  104.7447  1.7\n", ""),
        29,
        "15 readings",
    ));
    for (text, line, reason) in cases {
        let e = parse_err(&text);
        assert_eq!(e.file, "bad.txt");
        if line > 0 {
            assert_eq!(e.line, line, "{e}");
        }
        assert!(
            e.to_string().contains(reason),
            "expected \"{reason}\" in: {e}"
        );
    }
}

/// Parses `text` and imports it against the NXY variometer, which must fail.
fn import_err(text: &str) -> ImportError {
    let di = magpy::parse(text, "x").unwrap();
    magpy::to_set_file(&di, &mut magpy_vario("NXY"), &magpy_options()).unwrap_err()
}

#[test]
fn import_errors_name_the_problem() {
    // D readings not in four positions.
    let g = good()
        .replace("332.702  300", "130.702  300")
        .replace("332.7017  300", "130.7017  300");
    let e = import_err(&g);
    assert!(matches!(e, ImportError::Reading { .. }), "{e}");
    assert!(e.to_string().contains("each of D1-D4 needs two"), "{e}");
    // A D reading neither upright nor inverted.
    let g = good().replace("130.3228  100  1.4", "130.3228  150  1.4");
    let e = import_err(&g);
    assert!(
        e.to_string()
            .contains("reading 1 (line 15): a D reading's vertical angle is 100 or 300 gon"),
        "{e}"
    );
    // A reading outside the variometer files.
    let g = good().replace("2015-02-04_19:02:00", "2015-02-06_19:02:00");
    let e = import_err(&g);
    assert!(matches!(e, ImportError::Variometer { line: 15, .. }), "{e}");
    assert!(e.to_string().contains("no variometer file"), "{e}");
    // Columns that name no orientation when asked to go by the names: X, Y, Z is XYZ, fine;
    // so check the refusal of a set whose reading does not fit.
    let g = good().replace("129.2762  300  3.1", "129.2762  300  60.1");
    let e = import_err(&g);
    assert!(e.to_string().contains("does not fit"), "{e}");
    // No F: no PPM lines and a variometer without F data near the readings.
    let g = good();
    let start = g.find("PPM:\n").unwrap() + 5;
    let end = g.find("Result:").unwrap();
    let g = format!("{}{}", &g[..start], &g[end..]);
    let e = import_err(&g);
    assert!(
        e.to_string().contains("variometer F: no valid sample"),
        "{e}"
    );
}

/// MagPy's linear D-half estimator (pair means of φ + σ·asin(S/H) − variometer declination,
/// combined as in its `_calcdec`), applied to readings from our forward model with our
/// fitted parameters: tells whether a difference is the estimator or the data.
fn linear_d_half(set: &diflux_model::ReadingSet, r: &Reduction, s: &[f64]) -> [f64; 3] {
    let b = r.baseline.unwrap();
    let diflux_model::Baseline::Hez { n0, .. } = b else {
        panic!("HEZ")
    };
    let mut dl = Vec::new();
    for (k, rd) in set.readings[..8].iter().enumerate() {
        let v = rd.variometer.unwrap();
        let h = (n0 + v[0]).hypot(v[1]);
        let sg = if [0, 1, 4, 5].contains(&k) { 1.0 } else { -1.0 };
        dl.push(rd.pose.phi + sg * (s[k] / h).asin() - v[1].atan2(n0 + v[0]));
    }
    let d: Vec<f64> = (0..4).map(|j| (dl[2 * j] + dl[2 * j + 1]) / 2.0).collect();
    let w = |x: f64| diflux_model::angles::wrap_pi(x);
    let h0 = Field::from_vector(&b.field_vector(set.readings[0].variometer.unwrap())).horizontal();
    [
        w(d[0] - d[1] + d[2] - d[3]) / 4.0 * h0,
        w(-d[0] - d[1] + d[2] + d[3]) / 4.0 * h0,
        w(d[0] - d[1] - d[2] + d[3]) / 4.0 * h0,
    ]
}

/// MagPy's linear I-half estimator (its `_calcinc` combinations of zenith distances corrected
/// by asin(S/F), with the variometer x and z differences), returning [S0, ε·Z].
fn linear_i_half(set: &diflux_model::ReadingSet, r: &Reduction, s: &[f64]) -> [f64; 2] {
    use std::f64::consts::PI;
    let b = r.baseline.unwrap();
    let (mut s01, mut s02, mut s03, mut ez1, mut ez2, mut ez3) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut i0s = Vec::new();
    let mut fs = Vec::new();
    let southern = r.field.inclination < 0.0;
    for (cnt, rd) in set.readings[8..16].iter().enumerate() {
        let v = rd.variometer.unwrap();
        let f = b.field_vector(v).norm();
        fs.push(f);
        let rc = (s[8 + cnt] / f).asin();
        // Zenith distance from our β = 90° − z.
        let z = PI / 2.0 - rd.pose.beta;
        let mut s2 = if [0, 1, 6, 7].contains(&cnt) {
            1.0
        } else {
            -1.0
        };
        let s3 = s2;
        if southern {
            s2 = -s2;
        }
        let c = z - s2 * rc;
        let (i0, sigdf) = match cnt {
            0 | 1 => (c, 1.0),
            2 | 3 => (c - PI, -1.0),
            4 | 5 => (2.0 * PI - c, 1.0),
            _ => (PI - c, -1.0),
        };
        i0s.push(i0);
        s01 += sigdf * i0 / 2.0;
        s02 += sigdf * v[0] / 2.0;
        s03 += sigdf * v[2] / 2.0;
        ez1 += -s3 * sigdf * i0 / 2.0;
        ez2 += s3 * sigdf * v[0] / 2.0;
        ez3 += s3 * sigdf * v[2] / 2.0;
    }
    let mut inc = i0s.iter().sum::<f64>() / 8.0;
    if inc > PI / 2.0 {
        inc -= PI;
    }
    if inc < 0.0 {
        s01 = -s01;
    }
    let f = fs.iter().sum::<f64>() / 8.0;
    let s0 = -s01 / 4.0 * f - (s02 * inc.sin() - s03 * inc.cos()) / 4.0;
    let ez = (ez1 / 4.0 - (ez2 * inc.sin() - ez3 * inc.cos()) / (4.0 * f)) * f * inc.sin();
    [s0, ez]
}

#[test]
fn nxy_epsilon_z_difference_is_in_the_linear_estimator() {
    let file = "2015-02-04_19-02-00_2_NXY.txt";
    let di = magpy::parse(&di_text(file), file).unwrap();
    let (set, _) = magpy::to_set_file(&di, &mut magpy_vario("NXY"), &magpy_options()).unwrap();
    let rs = set.to_reading_set().unwrap();
    let r = reduce(&rs, Method::Exact).unwrap();
    // On the real readings MagPy's estimator gives MagPy's published figures.
    let observed: Vec<f64> = rs.readings.iter().map(|x| x.s_nt).collect();
    let real = linear_d_half(&rs, &r, &observed);
    println!(
        "linear on real readings: S0 {:.3} dH {:.3} eZ {:.3}",
        real[0], real[1], real[2]
    );
    // On readings our model predicts from our own fit (ε·Z = joint value).
    let errs = diflux_model::InstrumentErrors::collimation(r.gamma, r.epsilon, r.sensor_offset_nt);
    let b = r.baseline.unwrap();
    let model: Vec<f64> = rs
        .readings
        .iter()
        .map(|x| {
            diflux_model::sensor_output(&b.field_vector(x.variometer.unwrap()), &x.pose, &errs)
        })
        .collect();
    let synth = linear_d_half(&rs, &r, &model);
    println!(
        "linear on model readings: S0 {:.3} dH {:.3} eZ {:.3}; the model has S0 {:.3} dH {:.3} eZ {:.3}",
        synth[0], synth[1], synth[2], r.sensor_offset_nt, r.delta_h_nt, -r.epsilon_z_nt
    );
    let real_i = linear_i_half(&rs, &r, &observed);
    let synth_i = linear_i_half(&rs, &r, &model);
    println!(
        "I half, linear on real readings: S0 {:.3} eZ {:.3}",
        real_i[0], real_i[1]
    );
    println!(
        "I half, linear on model readings: S0 {:.3} eZ {:.3}",
        synth_i[0], synth_i[1]
    );
    // MagPy's estimators on our imported readings give MagPy's figures: same inputs.
    assert!((real[0] - 16.815).abs() < 0.005, "{real:?}");
    assert!((real[1] - -19.762).abs() < 0.005, "{real:?}");
    assert!((real[2] - -93.382).abs() < 0.005, "{real:?}");
    assert!((real_i[0] - 15.972).abs() < 0.005, "{real_i:?}");
    assert!((real_i[1] - -93.267).abs() < 0.005, "{real_i:?}");
    // On exact readings of our own fit they are off by what separates us from MagPy: our
    // difference from MagPy plus the estimators' bias is zero within 0.01 nT.
    let truth_ez = -r.epsilon_z_nt;
    let bias_d = synth[2] - truth_ez;
    let bias_i = synth_i[1] - truth_ez;
    let ours_minus_magpy_d = -r.d_half.epsilon_z_nt - -93.382;
    let ours_minus_magpy_i = -r.i_half.epsilon_z_nt - -93.267;
    println!(
        "eZ D: ours − MagPy {ours_minus_magpy_d:+.3}, estimator bias {bias_d:+.3}; \
         eZ I: ours − MagPy {ours_minus_magpy_i:+.3}, estimator bias {bias_i:+.3}"
    );
    assert!(bias_d.abs() > 0.05 && bias_i.abs() > 0.05);
    assert!((ours_minus_magpy_d + bias_d).abs() < 0.01);
    assert!((ours_minus_magpy_i + bias_i).abs() < 0.01);
}

/// A variometer that is not a directory of files: fixed values, with or without F.
struct Fixed {
    f: Option<f64>,
}

impl VariometerSource for Fixed {
    fn vector_at(&mut self, _: jiff::Timestamp) -> Result<VarioValues, VariometerError> {
        Ok(VarioValues {
            elements: ['H', 'E', 'Z'],
            orientation: diflux_model::Orientation::Hez,
            vector: [200.0, 290.0, 55.0],
        })
    }
    fn scalar_at(&mut self, _: jiff::Timestamp) -> Result<Option<f64>, VariometerError> {
        Ok(self.f)
    }
}

#[test]
fn import_refuses_a_contradicting_orientation_and_missing_f() {
    let sxy = magpy::parse(&di_text("2020-03-03_18-17-00_A_SXY.txt"), "s").unwrap();
    let mut hez = Fixed { f: Some(37_820.0) };
    let xyz = ImportOptions {
        orientation: magpy::VarioOrientation::Xyz,
        ..ImportOptions::default()
    };
    let e = magpy::to_set_file(&sxy, &mut hez, &xyz).unwrap_err();
    assert!(
        e.to_string()
            .contains("columns H E Z name an HEZ variometer, but the orientation given is XYZ"),
        "{e}"
    );
    let mut no_f = Fixed { f: None };
    let e = magpy::to_set_file(&sxy, &mut no_f, &ImportOptions::default()).unwrap_err();
    assert!(matches!(e, ImportError::NoScalar), "{e}");
    let opts = ImportOptions {
        scalar: magpy::ScalarSource::DiFile,
        ..ImportOptions::default()
    };
    let e = magpy::to_set_file(&sxy, &mut no_f, &opts).unwrap_err();
    assert!(matches!(e, ImportError::NoScalar), "{e}");
    let mut short = sxy.clone();
    short.positions.truncate(12);
    let e = magpy::to_set_file(&short, &mut hez, &ImportOptions::default()).unwrap_err();
    assert!(e.to_string().contains("12 readings"), "{e}");
    let e = magpy::read(std::path::Path::new("/nonexistent/di.txt")).unwrap_err();
    assert!(e.to_string().contains("cannot read"), "{e}");
}

#[test]
fn xyz_as_named_gives_xyz_baselines_and_the_same_field() {
    let file = "2015-02-04_19-02-00_2_NXY.txt";
    let di = magpy::read(&common::magpy_dir().join("difiles").join(file)).unwrap();
    let (set, report) =
        magpy::to_set_file(&di, &mut vario("NXY"), &ImportOptions::default()).unwrap();
    assert_eq!(report.orientation, diflux_model::Orientation::Xyz);
    assert_eq!(set.variometer.as_ref().unwrap().orientation, "XYZ");
    let rs = set.to_reading_set().unwrap();
    let r = reduce(&rs, Method::Exact).unwrap();
    assert!(matches!(
        r.baseline,
        Some(diflux_model::Baseline::Xyz { .. })
    ));
    let (hez, _) = import_and_reduce(file, "NXY");
    let (a, b) = (&r.field, &hez.field);
    println!(
        "XYZ vs HEZ at the mean time: dD {:.5}° dI {:.5}° dF {:.3} nT",
        wrap180((a.declination - b.declination) / DEG),
        (a.inclination - b.inclination) / DEG,
        a.intensity - b.intensity
    );
    // Both interpretations fit the same readings; they differ in how the variations between
    // readings are projected (H = 4116 nT here, so 1 nT of E is 0.014° of D).
    assert!(wrap180((a.declination - b.declination) / DEG).abs() < 0.05);
    assert!(((a.inclination - b.inclination) / DEG).abs() < 0.005);
    assert!((a.intensity - b.intensity).abs() < 0.5);
    println!(
        "residual RMS: XYZ {:.3} nT, HEZ {:.3} nT",
        r.residual_rms_nt.unwrap(),
        hez.residual_rms_nt.unwrap()
    );
    // The file's own header says "Sensor Orientation HDZ": the HEZ reading fits better.
    assert!(r.residual_rms_nt.unwrap() < 2.0);
    assert!(hez.residual_rms_nt.unwrap() < r.residual_rms_nt.unwrap());
}

#[test]
fn the_scale_reading_measures_the_scale_value() {
    let file = "2015-02-04_19-02-00_2_NXY.txt";
    let di = magpy::parse(&di_text(file), file).unwrap();
    let (set, report) =
        magpy::to_set_file(&di, &mut magpy_vario("NXY"), &ImportOptions::default()).unwrap();
    assert_eq!(report.scale_note, None);
    let scale = report.scale_reading.unwrap();
    assert!(scale.scale_reading);
    assert_eq!(scale.s_nt, 178.2);
    assert_eq!(set.readings.len(), 17);
    let r = reduce(&set.to_reading_set().unwrap(), Method::Exact).unwrap();
    println!("NXY scale value {:.4}", r.fluxgate_scale.value);
    assert_eq!(r.fluxgate_scale.readings, 1);
    assert!((r.fluxgate_scale.value - 1.0).abs() < 0.02);
    // Without it: 16 readings, the scale value assumed 1.
    let off = ImportOptions {
        scale_reading: false,
        ..magpy_options()
    };
    let (set, report) = magpy::to_set_file(&di, &mut magpy_vario("NXY"), &off).unwrap();
    assert_eq!(set.readings.len(), 16);
    assert!(report.scale_note.unwrap().contains("not used"));
    // SXY's last reading repeats an I position with the same residual: no scale value.
    let file = "2020-03-03_18-17-00_A_SXY.txt";
    let di = magpy::parse(&di_text(file), file).unwrap();
    let (set, report) =
        magpy::to_set_file(&di, &mut magpy_vario("SXY"), &ImportOptions::default()).unwrap();
    assert_eq!(set.readings.len(), 16);
    let note = report.scale_note.unwrap();
    assert!(
        note.contains("reading 17 (line 31)") && note.contains("0.03° to 0.5°"),
        "{note}"
    );
    assert!(!report.scale_reading.unwrap().scale_reading);
}

fn wic_vario() -> Variometer {
    Variometer::new(VariometerConfig {
        dir: common::magpy_dir().join("variometer"),
        pattern: FilePattern::parse("{iaga}%Y%m%dvsec.sec").unwrap(),
        iaga: "WIC".into(),
        gaps: GapLimits::default(),
    })
}

/// MagPy 2.0.2's `absolute_analysis(example6a, example5, example5)` (the test suite's MagPy
/// peer runs it; these are its figures): H, D and Z baselines and the scale value.
const MAGPY_6A: [f64; 4] = [25.43047, 4.249907594, -19.37399, 1.00302];

#[test]
fn example6a_with_e_h_z_f_columns_gives_magpys_baselines() {
    let file = "example6a.txt";
    let di = magpy::parse(&di_text(file), file).unwrap();
    let (set, report) =
        magpy::to_set_file(&di, &mut wic_vario(), &ImportOptions::default()).unwrap();
    assert_eq!(report.orientation, diflux_model::Orientation::Hez);
    let r = reduce(&set.to_reading_set().unwrap(), Method::Exact).unwrap();
    let Some(diflux_model::Baseline::Hez { n0, d0, z0 }) = r.baseline else {
        panic!("HEZ baselines")
    };
    let d0_deg = d0 / DEG;
    println!(
        "example6a: N0 {n0:.3} nT (MagPy {:.3}), D0 {d0_deg:.6}° (MagPy {:.6}°, {:+.2}″), \
         Z0 {z0:.3} nT (MagPy {:.3}), scale {:.4} (MagPy {:.4})",
        MAGPY_6A[0],
        MAGPY_6A[1],
        (d0_deg - MAGPY_6A[1]) * 3600.0,
        MAGPY_6A[2],
        r.fluxgate_scale.value,
        MAGPY_6A[3]
    );
    assert!((n0 - MAGPY_6A[0]).abs() < 0.1, "N0 {n0}");
    assert!(((d0_deg - MAGPY_6A[1]) * 3600.0).abs() < 1.0, "D0 {d0_deg}");
    assert!((z0 - MAGPY_6A[2]).abs() < 0.1, "Z0 {z0}");
    assert_eq!(r.fluxgate_scale.readings, 1);
    assert!((r.fluxgate_scale.value - 1.0).abs() < 0.01);
}

#[test]
fn an_orientation_override_that_contradicts_the_letters_is_refused() {
    let di = magpy::parse(&di_text("example6a.txt"), "example6a.txt").unwrap();
    let opts = ImportOptions {
        orientation: magpy::VarioOrientation::Xyz,
        ..ImportOptions::default()
    };
    let e = magpy::to_set_file(
        &di,
        &mut wic_vario().with_orientation(diflux_model::Orientation::Xyz),
        &opts,
    )
    .unwrap_err();
    let text = e.to_string();
    assert!(text.contains("wic20180829vsec.sec"), "{text}");
    assert!(
        text.contains("columns E H Z F name an HEZ variometer, but the orientation given is XYZ"),
        "{text}"
    );
    // The override that agrees is accepted and changes nothing.
    let hez = ImportOptions {
        orientation: magpy::VarioOrientation::Hez,
        ..ImportOptions::default()
    };
    let (a, _) = magpy::to_set_file(&di, &mut wic_vario(), &hez).unwrap();
    let (b, _) = magpy::to_set_file(&di, &mut wic_vario(), &ImportOptions::default()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn i_angles_that_contradict_are_named_and_by_order_imports_them() {
    let file = "A2_WIC_contradicting_i_faces.txt";
    let di = magpy::parse(&di_text(file), file).unwrap();
    let e = magpy::to_set_file(&di, &mut wic_vario(), &ImportOptions::default()).unwrap_err();
    let text = e.to_string();
    println!("{text}");
    for part in [
        "the I readings' horizontal angles contradict their vertical angles",
        "readings 9-16 give positions I1 I1 I3 I3 I1 I1 I3 I3",
        "reading 11 (line 24): horizontal 200.0000 gon puts it in the south face (I3), its \
         vertical 271.4454 gon and its place in the file make it I2 in the north face",
        "reading 14 (line 27)",
        "by their order in the file (I1 I1 I2 I2 I4 I4 I3 I3)",
    ] {
        assert!(text.contains(part), "expected \"{part}\" in: {text}");
    }
    assert!(!text.contains("reading 9 (line 22)"), "{text}");
    // By order, as MagPy takes it: the same result as the original file, whose horizontal
    // angles agree with their order.
    let by_order = ImportOptions {
        i_positions: magpy::IPositions::ByOrder,
        ..ImportOptions::default()
    };
    let (set, report) = magpy::to_set_file(&di, &mut wic_vario(), &by_order).unwrap();
    assert_eq!(report.i_positions, magpy::IPositions::ByOrder);
    let r = reduce(&set.to_reading_set().unwrap(), Method::Exact).unwrap();
    let original = magpy::parse(&di_text("example6a.txt"), "6a").unwrap();
    let (set6a, _) =
        magpy::to_set_file(&original, &mut wic_vario(), &ImportOptions::default()).unwrap();
    let r6a = reduce(&set6a.to_reading_set().unwrap(), Method::Exact).unwrap();
    let dd = (r.field.declination - r6a.field.declination) / DEG * 3600.0;
    let di_ = (r.field.inclination - r6a.field.inclination) / DEG * 3600.0;
    println!("by order vs example6a: dD {dd:+.3}″ dI {di_:+.3}″");
    // The gon file rounds every angle to 0.0001 gon (0.32″).
    assert!(dd.abs() < 1.0 && di_.abs() < 1.0, "dD {dd}″ dI {di_}″");
}
