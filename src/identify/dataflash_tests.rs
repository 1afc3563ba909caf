//! Unit tests of the DataFlash reader on logs built here byte by byte (the SITL's writer is
//! tested against this reader and pymavlink's DFReader in `tests/identify_dataflash.rs`).

use super::*;
use proptest::prelude::*;

/// A minimal DataFlash encoder: FMT records and records of the formats given.
struct Log(Vec<u8>);

impl Log {
    fn new() -> Log {
        let mut l = Log(Vec::new());
        l.fmt(FMT_TYPE, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
        l
    }

    /// The FMT of ATT (AP_AHRS's `log_Attitude`) as [`ATT`].
    fn fmt_att(&mut self) {
        let labels = "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw,AEKF";
        self.fmt(ATT, "ATT", "QccccCCCCB", labels);
    }

    /// The FMT of POS (AP_AHRS's `log_POS`) as [`POS`].
    fn fmt_pos(&mut self) {
        let labels = "TimeUS,Lat,Lng,Alt,RelHomeAlt,RelOriginAlt";
        self.fmt(POS, "POS", "QLLfff", labels);
    }

    fn fmt(&mut self, ty: u8, name: &str, format: &str, labels: &str) {
        let len = 3 + format
            .bytes()
            .map(|c| field_size(c).unwrap_or(1))
            .sum::<usize>();
        self.0
            .extend_from_slice(&[0xA3, 0x95, FMT_TYPE, ty, len as u8]);
        for (s, n) in [(name, 4), (format, 16), (labels, 64)] {
            let mut a = vec![0u8; n];
            a[..s.len()].copy_from_slice(s.as_bytes());
            self.0.extend_from_slice(&a);
        }
    }

    fn rec(&mut self, ty: u8, fields: &[u8]) {
        self.0.extend_from_slice(&[0xA3, 0x95, ty]);
        self.0.extend_from_slice(fields);
    }
}

const ATT: u8 = 1;
const POS: u8 = 2;
const RCOU: u8 = 3;
const PARM: u8 = 4;

fn le(parts: &[&[u8]]) -> Vec<u8> {
    parts.concat()
}

/// 2 s at 10 Hz: heading 90 deg (NED, east), moving east at 1 m/s, RCOU (1600, 1700),
/// a PARM; POS at 5 Hz.
fn drive() -> Vec<u8> {
    drive_for(20)
}

/// [`drive`] for `n` tenths of a second.
fn drive_for(n: u64) -> Vec<u8> {
    let mut l = Log::new();
    l.fmt_att();
    l.fmt_pos();
    l.fmt(RCOU, "RCOU", "QHHH", "TimeUS,C1,C2,C3");
    l.fmt(PARM, "PARM", "QNff", "TimeUS,Name,Value,Default");
    let mut name = [0u8; 16];
    name[..10].copy_from_slice(b"SERVO1_MIN");
    l.rec(
        PARM,
        &le(&[
            &0u64.to_le_bytes(),
            &name,
            &1100f32.to_le_bytes(),
            &1100f32.to_le_bytes(),
        ]),
    );
    let frame = LocalFrame::new(GeoPoint::new(42.0, -71.0, 0.0));
    for k in 0..=n {
        let t = 1_000_000 + k * 100_000;
        if k % 2 == 0 {
            let east = k as f64 * 0.1;
            let (lat, lon, _) = frame
                .from_ned(&nalgebra::Vector3::new(0.0, east, 0.0))
                .to_e7();
            l.rec(
                POS,
                &le(&[
                    &t.to_le_bytes(),
                    &lat.to_le_bytes(),
                    &lon.to_le_bytes(),
                    &[0; 12],
                ]),
            );
        }
        l.rec(
            ATT,
            &le(&[
                &t.to_le_bytes(),
                &[0; 8],
                &9000u16.to_le_bytes(),
                &9000u16.to_le_bytes(),
                &[0; 5],
            ]),
        );
        l.rec(
            RCOU,
            &le(&[
                &t.to_le_bytes(),
                &1600u16.to_le_bytes(),
                &0u16.to_le_bytes(),
                &1700u16.to_le_bytes(),
            ]),
        );
    }
    l.0
}

#[test]
fn reads_heading_position_pwm_and_params() {
    let log = read(&drive()).unwrap();
    assert_eq!(log.kind, LogKind::Dataflash);
    assert_eq!(log.samples.len(), 21);
    assert_eq!(log.params.get("SERVO1_MIN"), Some(&1100.0));
    for (k, s) in log.samples.iter().enumerate() {
        assert!((s.t - k as f64 * 0.1).abs() < 1e-9, "{s:?}");
        assert!(s.psi.abs() < 1e-9, "NED yaw 90 deg is east, psi 0: {s:?}");
        // Odd samples fall between two POS records: interpolated.
        assert!((s.east - k as f64 * 0.1).abs() < 0.02, "{s:?}");
        assert!(s.north.abs() < 0.02, "{s:?}");
        assert_eq!(s.pwm, Some((1600.0, 1700.0)));
        assert_eq!((s.vel_en, s.yaw_rate), (None, None));
    }
}

#[test]
fn detection() {
    assert!(looks_like(&drive()));
    assert!(!looks_like(b"t,x,y\n0,1,2\n"));
    assert!(!looks_like(&[0xA3, 0x95]));
    assert!(matches!(
        read(b"hello"),
        Err(LogError::Corrupt { offset: 0, .. })
    ));
}

#[test]
fn a_log_cut_inside_its_last_record_is_read_to_the_last_whole_one() {
    let b = drive();
    let log = read(&b[..b.len() - 5]).unwrap();
    // The last RCOU is cut: the last ATT is still there.
    assert_eq!(log.samples.len(), 21);
    let log = read(&b[..b.len() - 15 - 28]).unwrap();
    assert_eq!(log.samples.len(), 20);
}

#[test]
fn a_few_bad_bytes_are_skipped_many_are_an_error() {
    let mut b = drive_for(200);
    let n = b.len();
    // Break one ATT header in the middle: that record is lost, the rest is read.
    let at = (n / 2..n)
        .find(|&i| b[i..i + 3] == [0xA3, 0x95, ATT])
        .unwrap();
    b[at] = 0;
    let log = read(&b).unwrap();
    assert_eq!(log.samples.len(), 200);
    // Garbage over 1 % of the file.
    let mut b = drive_for(200);
    let at = (n / 2..n)
        .find(|&i| b[i..i + 3] == [0xA3, 0x95, ATT])
        .unwrap();
    b.splice(at..at, vec![0x55; n / 50]);
    match read(&b) {
        Err(LogError::Corrupt { offset, reason, .. }) => {
            assert_eq!(offset as usize, at);
            assert!(reason.contains("not DataFlash records"), "{reason}");
        }
        r => panic!("{r:?}"),
    }
}

#[test]
fn a_bad_fmt_is_an_error() {
    let mut l = Log::new();
    l.fmt(ATT, "ATT", "QX", "TimeUS,Yaw");
    assert!(matches!(
        read(&l.0),
        Err(LogError::Corrupt { offset: 89, .. })
    ));
    let mut l = Log::new();
    l.fmt(ATT, "ATT", "QC", "TimeUS");
    assert!(matches!(read(&l.0), Err(LogError::Corrupt { .. })));
}

#[test]
fn missing_heading_or_position_is_named() {
    let mut l = Log::new();
    l.fmt_pos();
    assert!(matches!(read(&l.0), Err(LogError::Missing(m)) if m.contains("ATT")));
    let b = drive();
    // Only FMT and ATT: drop POS records by giving POS a type no record uses.
    let mut l = Log::new();
    l.fmt_att();
    l.rec(ATT, &b[b.len() - 15 - 25..b.len() - 15]);
    assert!(matches!(read(&l.0), Err(LogError::Missing(m)) if m.contains("position")));
}

proptest! {
    #[test]
    fn truncated_or_mutated_logs_never_panic(
        cut in 0usize..4000,
        flips in proptest::collection::vec((0usize..4000, any::<u8>()), 0..8),
    ) {
        let mut b = drive();
        for (i, v) in flips {
            let n = b.len();
            b[i % n] = v;
        }
        b.truncate(cut.min(b.len()));
        if let Ok(log) = read(&b) {
            prop_assert!(log.samples.windows(2).all(|w| w[0].t <= w[1].t));
            prop_assert!(log.samples.iter().all(|s| s.east.is_finite() && s.north.is_finite() && s.psi.is_finite()));
        }
    }
}
