//! Log readers on damaged input (issue 12): truncated or corrupt logs give an error or fewer
//! samples, never a panic and never a wild model; the formats are told apart by content.

use std::sync::OnceLock;

use holdfast::identify::log::{LogError, LogKind};
use holdfast::identify::{identify, parse_log, IdentifyOptions};
use holdfast::lockstep::drive::record;
use holdfast_core::model::frames::{body_velocity_from_ned, psi_to_yaw_ned};
use proptest::prelude::*;

/// A 60 s drive with steps of both sticks on the shipped SITL, recorded once.
fn tlog() -> &'static [u8] {
    static LOG: OnceLock<Vec<u8>> = OnceLock::new();
    LOG.get_or_init(|| {
        let c = holdfast_sitl::SitlConfig::from_toml(holdfast::demo::SITL_TOML).unwrap();
        let sticks = [
            (5.0, (1700, 1750)),
            (12.0, (1300, 1750)),
            (19.0, (1700, 1300)),
            (26.0, (1500, 1800)),
            (33.0, (1200, 1700)),
            (40.0, (1800, 1650)),
            (47.0, (1500, 1250)),
        ];
        let log = record(&c, &sticks, 60.0, 10.0).unwrap().tlog;
        // The undamaged log does give a model: the damaged ones exercise the fit too.
        identify(&parse_log(&log).unwrap(), &IdentifyOptions::default()).unwrap();
        log
    })
}

/// A flight-log CSV made from the tlog's samples (the reader's columns, in the writer's
/// order).
fn csv() -> String {
    let log = parse_log(tlog()).unwrap();
    let mut s = String::from(holdfast::companion::flightlog::HEADER);
    s.push('\n');
    let ncol = s.split(',').count();
    for x in &log.samples {
        let (st, th) = x.pwm.unwrap_or((1500.0, 1500.0));
        let mut f = vec![String::new(); ncol];
        let (ve, vn) = x.vel_en.unwrap_or((0.0, 0.0));
        let nu = body_velocity_from_ned(vn, ve, psi_to_yaw_ned(x.psi), 0.0);
        let (u, v) = (nu[0], nu[1]);
        for (i, val) in [
            (0, x.t),
            (6, x.east),
            (7, x.north),
            (8, x.psi),
            (9, u),
            (10, v),
            (11, x.yaw_rate.unwrap_or(0.0)),
            (21, st),
            (22, th),
        ] {
            f[i] = format!("{val:.5}");
        }
        s.push_str(&f.join(","));
        s.push('\n');
    }
    s
}

#[test]
fn formats_are_detected_from_the_content() {
    assert_eq!(parse_log(tlog()).unwrap().kind, LogKind::Tlog);
    let c = csv();
    let log = parse_log(c.as_bytes()).unwrap();
    assert_eq!(log.kind, LogKind::FlightLogCsv);
    assert_eq!(log.samples.len(), parse_log(tlog()).unwrap().samples.len());
    assert!(matches!(
        parse_log(b"hello, world\n1,2,3\n"),
        Err(LogError::UnknownFormat)
    ));
    assert!(matches!(parse_log(&[]), Err(LogError::UnknownFormat)));
}

#[test]
fn a_tlog_cut_short_reads_what_is_there() {
    let b = tlog();
    let full = parse_log(b).unwrap().samples.len();
    let half = parse_log(&b[..b.len() / 2 + 3]).unwrap().samples.len();
    assert!(half > full / 3 && half < full * 2 / 3, "{half} of {full}");
}

#[test]
fn a_corrupt_tlog_names_the_byte() {
    let mut b = tlog().to_vec();
    // Overwrite a record's timestamp in the middle with garbage.
    let at = b.len() / 2;
    let mut k = at;
    // Find a record start: a plausible timestamp followed by a start byte.
    while !(b[k + 8] == 0xFD && b[k] == 0x00 && b[k + 1] == 0x06) {
        k += 1;
    }
    b[k..k + 8].copy_from_slice(&[0xFF; 8]);
    match parse_log(&b) {
        Err(LogError::Corrupt { kind, offset, .. }) => {
            assert_eq!(kind, LogKind::Tlog);
            assert_eq!(offset, k as u64);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_csv_with_a_bad_row_names_the_line() {
    let c = csv();
    let mut lines: Vec<&str> = c.lines().collect();
    lines[5] = "1.0,0,x,,,,,";
    let bad = lines.join("\n") + "\n";
    let e = parse_log(bad.as_bytes()).unwrap_err();
    assert!(e.to_string().contains("line 6"), "{e}");
    // A last line cut short is dropped.
    let cut = &c[..c.len() - 7];
    assert!(parse_log(cut.as_bytes()).is_ok());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Truncated anywhere and with bytes changed: the readers and the fit return, never panic;
    /// a model that comes out passed the controller's checks (finite, LQR accepts it).
    #[test]
    fn damaged_logs_never_panic(
        cut in 0.0f64..1.0,
        edits in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 0..20),
        as_csv in any::<bool>(),
    ) {
        let mut b = if as_csv { csv().into_bytes() } else { tlog().to_vec() };
        for (at, v) in edits {
            let i = ((b.len() - 1) as f64 * at) as usize;
            b[i] = v;
        }
        b.truncate((b.len() as f64 * cut) as usize);
        if let Ok(log) = parse_log(&b) {
            if let Ok(id) = identify(&log, &IdentifyOptions::default()) {
                prop_assert!(id.vessel.validate("vessel").is_ok());
            }
        }
    }
}

/// A servo stream at another phase than the positions' (as after a ground station asks for
/// its streams again): each sample's PWM is the last servo report and says how old it is.
#[test]
fn a_tlog_servo_report_keeps_its_age() {
    use holdfast::identify::tlog;
    use holdfast_mav::dialect::MavMessage;
    let mut shifted = Vec::new();
    for (t, h, mut m) in tlog::records(tlog()).unwrap() {
        if let MavMessage::SERVO_OUTPUT_RAW(s) = &mut m {
            s.time_usec = s.time_usec.saturating_sub(60_000);
        }
        tlog::write_record(&mut shifted, t, &h, &m);
    }
    let (a, b) = (parse_log(tlog()).unwrap(), parse_log(&shifted).unwrap());
    assert_eq!(a.samples.len(), b.samples.len());
    let with_pwm = |l: &holdfast::identify::log::DriveLog| {
        l.samples.iter().filter(|s| s.pwm.is_some()).count()
    };
    assert!(with_pwm(&b) + 2 >= with_pwm(&a) && with_pwm(&a) > 500);
    for (x, y) in a.samples.iter().zip(&b.samples) {
        if x.pwm.is_some() && y.pwm.is_some() {
            assert!(x.pwm_age.abs() < 1e-6, "{x:?}");
            assert!((y.pwm_age - 0.06).abs() < 1e-6, "{y:?}");
            assert_eq!(x.pwm, y.pwm, "the same report, 60 ms earlier");
        }
    }
}
