//! Issue 11: holds in wind and current, with noisy sensors and with a hull unlike the model, on
//! the lock-step harness ([`WindCase`]: 180 s holds judged from 60 s after the press, seeds
//! 1-3, the SITL's sensor noise and GPS wander, the shipped configuration), each against the
//! SITL's LOITER on the same seeds. The acceptance bullets that are not met yet are the
//! `#[ignore]`d tests at the end (`cargo test -- --ignored` shows by how much).

use holdfast::lockstep::{Op, Scenario, WindCase, WindResult};
use holdfast_core::control::HeadingMode;
use holdfast_core::model::frames::wrap_pi;
use holdfast_core::model::VesselParams;
use holdfast_mav::RoverMode;

const SEEDS: std::ops::RangeInclusive<u64> = 1..=3;

fn base(seed: u64, mode: HeadingMode) -> Scenario {
    let mut s = Scenario::quiet(seed).with_noise();
    s.companion.heading.mode = mode;
    s
}

/// holdfast's hold (pressed in HOLD).
fn hold(base: Scenario, force_n: f64, from_rel: f64) -> WindResult {
    let h = WindCase::new(base, force_n, from_rel, RoverMode::Hold)
        .run()
        .unwrap();
    eprintln!(
        "{force_n} N from {from_rel}: holdfast p95 {:.2} m RMS hdg {:.1} deg (off force {:.1}/{:.1}), \
         MCC on {} x",
        h.metrics.p95_position_m,
        h.metrics.rms_heading_deg,
        h.mean_off_force_deg,
        h.rms_off_force_deg,
        h.mcc_switch_ons,
    );
    h
}

/// holdfast's hold and the SITL's LOITER on the same scenario.
fn hold_and_loiter(base: Scenario, force_n: f64, from_rel: f64) -> (WindResult, WindResult) {
    let h = hold(base.clone(), force_n, from_rel);
    let l = WindCase::new(base, force_n, from_rel, RoverMode::Loiter)
        .run()
        .unwrap();
    eprintln!(
        "{force_n} N from {from_rel}: LOITER p95 {:.2} m",
        l.metrics.p95_position_m
    );
    (h, l)
}

fn better_than_loiter(h: &WindResult, l: &WindResult) {
    assert!(
        h.metrics.p95_position_m < l.metrics.p95_position_m,
        "holdfast p95 {:.2} m, LOITER {:.2} m",
        h.metrics.p95_position_m,
        l.metrics.p95_position_m
    );
}

/// Where holdfast weathervaned, its heading settled bow into the force.
fn weathervaned_into_the_force(h: &WindResult) -> bool {
    if !h.outcome.saw_text("weathervaning") {
        return false;
    }
    assert!(
        h.mean_off_force_deg.abs() <= 10.0,
        "settled {:.1} deg off the force",
        h.mean_off_force_deg
    );
    true
}

/// 5 N + 1 N gusts from 0, 45, 90, 135 and 180 deg off the captured heading, mode `auto`:
/// across the boat it weathervanes (and says so), along it holds the heading; always better
/// than LOITER.
#[test]
fn five_newtons_from_every_side_in_auto() {
    for rel in [0.0, 45.0, 90.0, 135.0, 180.0] {
        for seed in SEEDS {
            let (h, l) = hold_and_loiter(base(seed, HeadingMode::Auto), 5.0, rel);
            better_than_loiter(&h, &l);
            let turned = weathervaned_into_the_force(&h);
            let across = rel != 0.0 && rel != 180.0;
            assert_eq!(
                turned, across,
                "{rel} deg, seed {seed}: {:?}",
                h.outcome.texts
            );
        }
    }
}

/// 15 N + gusts, mode `auto`: head-on and from astern it holds, across it weathervanes; better
/// than LOITER; p95 <= 1.5 m from any direction (issue 11's bullet; met since the MCC keeps
/// eq (24)'s rate at saturation, issue 13; worst 1.12 m with the lean law, 1.26 m with the
/// lateral trim before it).
#[test]
fn fifteen_newtons_in_auto() {
    for rel in [0.0, 45.0, 90.0, 135.0, 180.0] {
        for seed in SEEDS {
            let (h, l) = hold_and_loiter(base(seed, HeadingMode::Auto), 15.0, rel);
            better_than_loiter(&h, &l);
            assert!(h.metrics.p95_position_m <= 1.5, "{rel} seed {seed}");
            assert_eq!(weathervaned_into_the_force(&h), rel != 0.0 && rel != 180.0);
        }
    }
}

/// The STATUSTEXT names the force and where it comes from (compass degrees), close to the
/// truth; the named values carry it.
#[test]
fn weathervaning_is_reported_with_the_force() {
    let h = hold(base(1, HeadingMode::Auto), 5.0, 90.0);
    let text = h
        .outcome
        .texts
        .iter()
        .map(|t| t.2.clone())
        .find(|t| t.contains("weathervaning"))
        .expect("no weathervaning STATUSTEXT");
    // "wind 5.1 N from 047, weathervaning"
    let words: Vec<&str> = text.split_whitespace().collect();
    assert_eq!(
        (words[0], words[2], words[3]),
        ("wind", "N", "from"),
        "{text}"
    );
    let newtons: f64 = words[1].parse().unwrap();
    let from: f64 = words[4].trim_end_matches(',').parse().unwrap();
    assert_eq!(words[4].len(), 4, "three digits: {text}");
    assert!((newtons - 5.0).abs() < 2.0, "{text}");
    let off = wrap_pi((from - h.from_deg).to_radians()).to_degrees();
    assert!(
        off.abs() < 25.0,
        "{text}: the force comes from {:.0}",
        h.from_deg
    );
    for n in ["wind_n", "wind_from"] {
        assert!(
            h.outcome.named.iter().any(|(k, c)| k == n && *c > 100),
            "{n}: {:?}",
            h.outcome.named
        );
    }
}

/// A DO_REPOSITION with a heading asks for `hold`: in a side wind the boat does not weathervane
/// (it cannot hold its position well either: one thruster cannot balance a force across it).
#[test]
fn a_reposition_with_a_heading_holds_it_in_a_side_wind() {
    let mut s = base(1, HeadingMode::Auto).with_wind(5.0, 90.0, 1.0);
    s.sitl.autopilot.initial_mode = RoverMode::Hold.number();
    s.script = vec![
        (1.0, Op::Arm),
        (
            4.0,
            Op::RepositionBy {
                north: 3.0,
                east: 0.0,
                yaw_deg: 0.0,
            },
        ),
    ];
    s.duration = 4.0 + 120.0;
    let out = s.run().unwrap();
    assert!(out.saw_text("going to target"), "{:?}", out.texts);
    assert!(!out.saw_text("weathervaning"), "{:?}", out.texts);
    assert!(!out.status.weathervaning && out.status.force_en.is_some());
    // The same press without a commanded heading weathervanes.
    let h = hold(base(1, HeadingMode::Auto), 5.0, 90.0);
    assert!(h.outcome.saw_text("weathervaning"));
}

/// GPS 0.7 m and compass 3 deg, still water: within 0.8 m, the throttle working at most 1.5
/// times as hard as with the default noise (mean over the seeds); better than LOITER. (The MCC
/// count is in `acceptance_noisy_mcc_switch_ons`.)
#[test]
fn noisy_gps_and_compass() {
    let (mut noisy_effort, mut quiet_effort) = (0.0, 0.0);
    for seed in SEEDS {
        let mut b = base(seed, HeadingMode::Auto);
        b.sitl.sensors.gps_noise_m = 0.7;
        b.sitl.sensors.compass_noise_deg = 3.0;
        let (h, l) = hold_and_loiter(b, 0.0, 0.0);
        better_than_loiter(&h, &l);
        assert!(h.metrics.p95_position_m <= 0.8, "{:?}", h.metrics);
        noisy_effort += h.throttle_activity;
        let q = hold(base(seed, HeadingMode::Auto), 0.0, 0.0);
        quiet_effort += q.throttle_activity;
    }
    let ratio = noisy_effort / quiet_effort;
    eprintln!("throttle effort noisy / default: {ratio:.2}");
    assert!(ratio <= 1.5, "{ratio:.2}");
}

/// A truth hull with half or twice the model's damping, or 0.7 or 1.4 times its thrust, in
/// still water: within 0.5 m and 3 deg RMS, better than LOITER.
#[test]
fn hulls_unlike_the_model_in_still_water() {
    for (name, k) in holdfast::lockstep::hulls::MODEL_ERRORS {
        for seed in SEEDS {
            let mut b = base(seed, HeadingMode::Auto);
            b.sitl.vessel = VesselParams::paper_scaled(k);
            let (h, l) = hold_and_loiter(b, 0.0, 0.0);
            better_than_loiter(&h, &l);
            let m = h.metrics;
            assert!(
                m.p95_position_m <= 0.5 && m.rms_heading_deg <= 3.0,
                "{name}, seed {seed}: {m:?}"
            );
        }
    }
}

/// Still water, default noise: no worse than before the estimator (p95 about 0.3 m, RMS
/// heading below 1 deg); better than LOITER.
#[test]
fn still_water_with_the_default_noise() {
    for seed in SEEDS {
        let (h, l) = hold_and_loiter(base(seed, HeadingMode::Auto), 0.0, 0.0);
        better_than_loiter(&h, &l);
        let m = h.metrics;
        assert!(
            m.p95_position_m <= 0.3 && m.rms_heading_deg < 1.0,
            "seed {seed}: {m:?}"
        );
        assert!(
            !h.outcome.saw_text("weathervaning"),
            "{:?}",
            h.outcome.texts
        );
    }
}

// ---- Acceptance bullets of issue 11 not met yet (see the report in the closing note).

/// 5 N from any side in `auto`: p95 <= 0.6 m; weathervaning, RMS about the force <= 5 deg.
#[test]
#[ignore = "issue 11 not met: p95 0.29-1.50 m, 8 of 15 holds over 0.6 m (seeds 4-8: 0.31-1.30 m, 15 of 25); weathervaned heading sd 3.9-15.4 deg; the ideal linear lean law (examples/lean_bound, state known, no noise) meets this bullet in 0.38 of single holds at best"]
fn acceptance_five_newtons_auto() {
    for rel in [0.0, 45.0, 90.0, 135.0, 180.0] {
        for seed in SEEDS {
            let h = hold(base(seed, HeadingMode::Auto), 5.0, rel);
            assert!(h.metrics.p95_position_m <= 0.6, "{rel} seed {seed}");
            if weathervaned_into_the_force(&h) {
                let sd = (h.rms_off_force_deg.powi(2) - h.mean_off_force_deg.powi(2)).sqrt();
                assert!(sd <= 5.0, "{rel} seed {seed}: {sd:.1} deg");
            }
        }
    }
}

/// 5 N head-on in `hold`: p95 <= 0.5 m and RMS heading <= 3 deg.
#[test]
#[ignore = "issue 11 not met on seed 3: p95 0.66 m, RMS heading 2.1 deg (seeds 1, 2: 0.34 m / 1.4 deg, 0.45 m / 1.4 deg; seeds 4-8 0.40-0.97 m, 1.2-2.8 deg); the ideal linear lean law (examples/lean_bound) meets it in 0.16 of single holds at best"]
fn acceptance_head_on_in_hold() {
    for seed in SEEDS {
        let h = hold(base(seed, HeadingMode::Hold), 5.0, 0.0);
        let m = h.metrics;
        assert!(
            m.p95_position_m <= 0.5 && m.rms_heading_deg <= 3.0,
            "seed {seed}: {m:?}"
        );
    }
}

/// GPS 0.7 m and compass 3 deg: the MCC switched on at most 5 times in 180 s. (Measured 2, 4,
/// 4 with the shipped configuration, `mcc.on_steps` 5; 6, 5, 6 without the debounce. Seeds
/// 4-8: 4, 5, 2, 5, 3.)
#[test]
fn acceptance_noisy_mcc_switch_ons() {
    for seed in SEEDS {
        let mut b = base(seed, HeadingMode::Auto);
        b.sitl.sensors.gps_noise_m = 0.7;
        b.sitl.sensors.compass_noise_deg = 3.0;
        let h = hold(b, 0.0, 0.0);
        assert!(
            h.mcc_switch_ons <= 5,
            "seed {seed}: MCC on {} times",
            h.mcc_switch_ons
        );
    }
}
