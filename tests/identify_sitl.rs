//! Identification on the SITL (issue 12): four truth hulls unlike the paper's, the shipped
//! sensor noise with a 0.3 m GPS wander, a scripted 5-minute drive in MANUAL recorded as the
//! ground station's .tlog, the fit; then holding with the identified model against holding
//! with the truth model on the same seeds (judged on the simulator's truth).

use holdfast::identify::{identify, parse_log, Identified, IdentifyError, IdentifyOptions};
use holdfast::lockstep::drive::{manoeuvre, record, Recording};
use holdfast::lockstep::identify::ParamErrors;
use holdfast::lockstep::Scenario;
use holdfast_core::model::VesselParams;
use holdfast_sitl::SitlConfig;

/// Damping and b_i between 0.5x and 2x the paper's; hull 2 with a23, a32.
fn hull(k: usize) -> VesselParams {
    let (a11, a22, a23, a32, a33, b1, b2, b3) = match k {
        0 => (-0.15, -0.25, 0.0, 0.0, -0.35, 0.30, 0.08, -0.25),
        1 => (-0.06, -0.30, 0.0, 0.0, -0.80, 0.12, 0.18, -0.12),
        2 => (-0.12, -0.20, 0.05, -0.04, -0.60, 0.25, 0.14, -0.22),
        _ => (-0.18, -0.10, 0.0, 0.0, -0.30, 0.15, 0.07, -0.30),
    };
    VesselParams {
        a11,
        a22,
        a23,
        a32,
        a33,
        b1,
        b2,
        b3,
        ..VesselParams::paper()
    }
}

/// The shipped SITL (sensor noise included) with a truth hull and a 0.3 m GPS wander.
fn sitl(v: VesselParams, seed: u64) -> SitlConfig {
    let mut c = SitlConfig::from_toml(holdfast::demo::SITL_TOML).unwrap();
    c.vessel = v;
    c.sim.seed = seed;
    c.sensors.gps_wander_m = 0.3;
    c
}

fn record_hull(k: usize) -> Recording {
    record(
        &sitl(hull(k), 7 + k as u64),
        &manoeuvre(300.0, k as u64),
        300.0,
        10.0,
    )
    .unwrap()
}

fn identify_bytes(bytes: &[u8]) -> Identified {
    let log = parse_log(bytes).unwrap();
    identify(&log, &IdentifyOptions::default()).unwrap()
}

fn identify_hull(k: usize) -> Identified {
    identify_bytes(&record_hull(k).tlog)
}

/// Each hull within the 10 % and 0.02. Earlier bounds were set from 16 fits of it
/// (this drive and 7 with other noise and manoeuvre seeds, each from its tlog and its `.bin`;
/// 21 Dec, the samples after a command change weighted apart): worst errors hull 0 6.4 % / 0.014, hull 1 2.5 % / 0.017, hull 2
/// 5.2 % / 0.024 (`a23`), hull 3 6.9 % / 0.008. 63 of the 64 fits meet the 10 % and
/// 0.02 (hulls 16, 16, 15, 16 of 16; before, with one weight per output, 60: worst 8.3 % /
/// 0.025, 2.6 % / 0.019, 7.6 % / 0.034, 9.5 % / 0.016; with 16 s windows weighted once, 21-22
/// of 32 tlogs). This scripted drive excites less than
/// `identify --run`'s, whose acceptance is tests/scenario_identify.rs. Hull 2 has `a23`,
/// `a32` and at full throttle (2.2 m/s) unstable sway and yaw. See docs/identify.md.
///
/// 22 Dec, with the tlog's recorded overrides timing the servo changes, 16 drives per hull
/// (this one and 15 with SITL seed 7 + k + 1000 s and manoeuvre seed k + 10 s, s = 1..15):
/// 62 of 64 tlogs and 61 of 64 `.bin`s within the bounds (the servo reports alone:
/// 61 of 64 tlogs, failing on other drives). Worst over tlog and `.bin`: hull 0 9.0 % / 0.027,
/// hull 1 4.5 % / 0.064 (one tlog; the same drive's `.bin` 0.005), hull 2 2.9 % / 0.011,
/// hull 3 14.7 % / 0.020 (`.bin`s). Hull 2's couplings are held to the 0.02 now
/// (0.03 before).
///
/// The same drive's DataFlash `.bin`, as the SITL writes it like ArduPilot's SD card, is held
/// to the same bounds.
#[test]
fn four_hulls_are_recovered_from_a_tlog_and_the_autopilots_bin() {
    let mut bad = Vec::new();
    let recordings: Vec<_> = (0..4).map(|k| (k, record_hull(k))).collect();
    for (k, rec, kind) in recordings
        .iter()
        .flat_map(|(k, rec)| [(*k, rec, "tlog"), (*k, rec, "bin")])
    {
        let v = hull(k);
        let id = identify_bytes(if kind == "tlog" { &rec.tlog } else { &rec.bin });
        let ParamErrors { rel, abs, .. } = ParamErrors::of(&v, &id.vessel);
        let name = format!("{k} ({kind})");
        eprintln!(
            "hull {name}: rel a11 a22 a33 b1 b2 b3 {rel:.3?}, abs a23 a32 {abs:.3?}\n{}",
            id.report.table()
        );
        let (tol_rel, tol_abs) = (0.10, 0.02);
        for (i, e) in rel.iter().enumerate() {
            if *e > tol_rel {
                bad.push(format!("hull {name} param {i}: {e:.3} > {tol_rel}"));
            }
        }
        for (i, e) in abs.iter().enumerate() {
            if *e > tol_abs {
                bad.push(format!("hull {name} cross {i}: {e:.3} > {tol_abs}"));
            }
        }
        let h = id.report.held_out.expect("a held-out part");
        assert!(h.rms_velocity_m_s < 0.2, "hull {name}: {h:?}");
    }
    assert!(bad.is_empty(), "{bad:#?}");
}

/// p95 position error of a hold with the companion's model `model` on truth hull `truth`.
fn hold_p95(truth: VesselParams, model: VesselParams, seed: u64) -> f64 {
    let mut s = Scenario::hold_while_coasting(seed).with_noise();
    s.sitl.vessel = truth;
    s.sitl.sensors.gps_wander_m = 0.3;
    s.companion.controller.vessel = model;
    let out = s.run().unwrap();
    out.hold_metrics(30.0, (1.0, 10.0))
        .expect("holdfast engaged")
        .p95_position_m
}

/// Holding with the identified model: p95 position error within 20 % of holding with the
/// truth model, same seeds (hold_while_coasting with noise and wander), for every hull; the
/// p95 of each hull is the mean over seeds 1-10 of each hold's p95.
///
/// Why ten seeds: one 120 s hold's p95 is a poor sample of how well a model holds. With the
/// truth model itself it ranges 0.22-0.77 m over these seeds, and which hold runs the MCC once
/// more is chance: a model 4 % off in b2 held 0.49 m against the truth model's 0.33 m on hull
/// 0 seed 1 (+49 %) and 0.53 m against 0.59 m on seed 6. Measured means (truth, identified):
/// hull 0 0.411 / 0.413 m, hull 1 0.560 / 0.521, hull 2 0.454 / 0.440, hull 3 0.490 / 0.510
/// (+4.0 %) (15 Dec, after the output error's windows followed the instability; before: 0.455
/// / 0.460, 0.472 / 0.467, 0.452 / 0.444, 0.442 / 0.470); single pairs differed by up to +49
/// % (hull 0 seed 1) and -19 %.
#[test]
fn holding_with_the_identified_model_is_as_good_as_with_the_truth() {
    let mut bad = Vec::new();
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    for k in 0..4 {
        let v = hull(k);
        let id = identify_hull(k);
        let (mut with_truth, mut with_fit) = (Vec::new(), Vec::new());
        for seed in 1u64..=10 {
            with_truth.push(hold_p95(v, v, seed));
            with_fit.push(hold_p95(v, id.vessel, seed));
        }
        let (t, f) = (mean(&with_truth), mean(&with_fit));
        eprintln!(
            "hull {k}: mean p95 truth model {t:.3} m, identified {f:.3} m ({:+.1} %)\n  truth {with_truth:.3?}\n  ident {with_fit:.3?}",
            100.0 * (f / t - 1.0)
        );
        if f > 1.2 * t {
            bad.push(format!("hull {k}: {f:.3} > 1.2 x {t:.3}"));
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}

/// The boat at rest (armed, MANUAL, sticks centred): a clear error naming what is missing.
#[test]
fn a_drive_at_rest_is_refused_by_name() {
    let rec = record(&sitl(hull(0), 3), &[(5.0, (1500, 1500))], 60.0, 10.0).unwrap();
    let log = parse_log(&rec.tlog).unwrap();
    match identify(&log, &IdentifyOptions::default()) {
        Err(IdentifyError::NotExcited(what)) => {
            for needle in ["thrust", "steering", "speed", "turning"] {
                assert!(what.contains(needle), "{what}");
            }
        }
        other => panic!("{other:?}"),
    }
}

/// `holdfast identify --log drive.tlog --out vessel.toml --plots DIR`: the [vessel] written is
/// what `holdfast run` loads (the shipped config with its [vessel] replaced), the plots exist.
#[test]
fn the_cli_writes_a_vessel_holdfast_run_loads() {
    use holdfast::companion::config::SHIPPED_TOML;
    use holdfast::companion::CompanionConfig;
    use holdfast::identify::cli::{run, LogArgs};
    let dir = std::env::temp_dir().join(format!("holdfast-identify-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rec = record(&sitl(hull(1), 21), &manoeuvre(300.0, 5), 300.0, 10.0).unwrap();
    let log = dir.join("drive.tlog");
    std::fs::write(&log, &rec.tlog).unwrap();
    let out = dir.join("vessel.toml");
    run(
        LogArgs {
            log: log.clone(),
            out: Some(out.clone()),
            plots: Some(dir.join("plots")),
            masses: None,
            holdout: 0.2,
        },
        &CompanionConfig::shipped().unwrap(),
    )
    .unwrap();
    let vessel = std::fs::read_to_string(&out).unwrap();
    let start = SHIPPED_TOML.find("[vessel]").unwrap();
    let end = SHIPPED_TOML.find("\n[lqr]").unwrap();
    let text = format!(
        "{}{}{}",
        &SHIPPED_TOML[..start],
        vessel,
        &SHIPPED_TOML[end..]
    );
    let cfg = CompanionConfig::from_toml(&text).unwrap();
    let v = cfg.controller.vessel;
    let want = identify(&parse_log(&rec.tlog).unwrap(), &IdentifyOptions::default())
        .unwrap()
        .vessel;
    for (a, b) in [
        (v.a11, want.a11),
        (v.a33, want.a33),
        (v.b2, want.b2),
        (v.b3, want.b3),
    ] {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
    assert_ne!(v, VesselParams::paper());
    for f in [
        "velocity.png",
        "yaw_rate.png",
        "position.png",
        "heading.png",
    ] {
        let len = std::fs::metadata(dir.join("plots").join(f)).unwrap().len();
        assert!(len > 10_000, "{f}: {len} bytes");
    }
    std::fs::remove_dir_all(&dir).ok();
}
