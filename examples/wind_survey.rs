//! Scratch survey of wind holds (development aid): `cargo run --release --example wind_survey`.
use holdfast::lockstep::{Scenario, WindCase};
use holdfast_mav::RoverMode;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let force: f64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(5.0);
    let rels: Vec<f64> = args
        .get(2)
        .map(|a| a.split(',').filter_map(|v| v.parse().ok()).collect())
        .unwrap_or(vec![0.0, 45.0, 90.0, 135.0, 180.0]);
    let mode = args.get(3).cloned().unwrap_or("auto".into());
    if mode == "chain" {
        let mut sc = Scenario::hold_while_coasting(1).with_noise();
        if let Ok(sets) = std::env::var("SET") {
            let sets: Vec<String> = sets.split_whitespace().map(String::from).collect();
            sc.companion = holdfast::companion::CompanionConfig::from_toml_with_overrides(
                holdfast::companion::config::SHIPPED_TOML,
                &sets,
            )?;
        }
        if let Ok(w) = std::env::var("WANDER") {
            sc.sitl.sensors.gps_wander_m = w.parse()?;
        }
        sc.sitl.output.mot_thr_min = 10.0;
        sc.sitl.output.rc3_dz = 30;
        sc.sitl.output.mot_slewrate = 100.0;
        sc.companion.log.csv = Some("/tmp/chain.csv".into());
        let out = sc.run()?;
        println!("{:?}", out.hold_metrics(90.0, (0.5, 5.0)));
        println!("{:?}", out.texts.iter().map(|t| format!("{:.0}:{}", t.0, t.2)).collect::<Vec<_>>());
        return Ok(());
    }
    if mode == "trace" {
        return trace(1, force, rels[0]);
    }
    for rel in rels {
        for seed in 1..=3 {
            let mut base = Scenario::quiet(seed).with_noise();
            if let Ok(sets) = std::env::var("SET") {
                let sets: Vec<String> = sets.split_whitespace().map(String::from).collect();
                base.companion = holdfast::companion::CompanionConfig::from_toml_with_overrides(
                    holdfast::companion::config::SHIPPED_TOML,
                    &sets,
                )?;
            }
            if let Ok(d) = std::env::var("DAMP") {
                let d: f64 = d.parse()?;
                let v = &mut base.sitl.vessel;
                v.a11 *= d;
                v.a22 *= d;
                v.a33 *= d;
            }
            if let Ok(b) = std::env::var("BGAIN") {
                let b: f64 = b.parse()?;
                let v = &mut base.sitl.vessel;
                v.b1 *= b;
                v.b2 *= b;
                v.b3 *= b;
            }
            if std::env::var("NOISY").is_ok() {
                base.sitl.sensors.gps_noise_m = 0.7;
                base.sitl.sensors.compass_noise_deg = 3.0;
            }
            if let Ok(w) = std::env::var("WANDER") {
                base.sitl.sensors.gps_wander_m = w.parse()?;
            }
            base.companion.heading.mode = match mode.as_str() {
                "hold" => holdfast_core::control::HeadingMode::Hold,
                "wv" => holdfast_core::control::HeadingMode::Weathervane,
                _ => holdfast_core::control::HeadingMode::Auto,
            };
            if std::env::var("LOG").is_ok() {
                base.companion.log.csv = Some(format!("/tmp/wind_{force}_{rel}_{seed}.csv").into());
            }
            let t0 = std::time::Instant::now();
            let keeper = if std::env::var("LOITER").is_ok() { RoverMode::Loiter } else { RoverMode::Hold };
            let mut case = WindCase::new(base, force, rel, keeper);
            if force == 0.0 {
                case.gust_std_n = 0.0;
            }
            let r = case.run()?;
            let m = r.metrics;
            println!(
                "F {force} rel {rel:>5} seed {seed}: p95 {:.2} max {:.2} rmsH {:.1} offF {:.1}/{:.1} sd {:.1} mcc {} act {:.3} [{:.2}s] {:?}",
                m.p95_position_m, m.max_position_m, m.rms_heading_deg, r.mean_off_force_deg, r.rms_off_force_deg,
                (r.rms_off_force_deg.powi(2) - r.mean_off_force_deg.powi(2)).max(0.0).sqrt(),
                r.mcc_switch_ons, r.throttle_activity, t0.elapsed().as_secs_f64(),
                r.outcome.texts.iter().filter(|t| t.2.contains("wind")).map(|t| format!("{:.0}:{}", t.0, t.2)).collect::<Vec<_>>()
            );
        }
    }
    Ok(())
}

#[allow(dead_code)]
pub fn trace(seed: u64, force: f64, from: f64) -> anyhow::Result<()> {
    use holdfast::lockstep::Op;
    let mut s = Scenario::quiet(seed).with_noise().with_wind(force, from, 1.0).with_duration(120.0);
    s.script = vec![
        (1.0, Op::Arm),
        (1.2, Op::Mode(RoverMode::Manual)),
        (1.5, Op::Drive { steering: 1500, throttle: 1750 }),
        (13.5, Op::StopDriving),
        (14.0, Op::Mode(RoverMode::Hold)),
    ];
    let mut ses = s.start()?;
    let mut next = 0.0;
    while ses.t() < 120.0 {
        ses.step();
        if ses.t() >= next {
            next += 2.0;
            let tr = ses.h.truth();
            let st = ses.h.companion.control_station();
            let e = st.estimator();
            let s9 = e.state();
            let c = tr.eta[2].cos(); let sn = tr.eta[2].sin();
            let fb = (c * tr.force_en[0] + sn * tr.force_en[1], -sn * tr.force_en[0] + c * tr.force_en[1]);
            let (ec, es) = (s9[2].cos(), s9[2].sin());
            let efb = (ec * s9[6] + es * s9[7], -es * s9[6] + ec * s9[7]);
            println!("{:6.1} truth nu {:+.3} {:+.3} {:+.3} psi {:+.3} Fb {:+.2} {:+.2} | est nu {:+.3} {:+.3} {:+.3} psi {:+.3} Fb {:+.2} {:+.2} N {:+.2} std {:.2} | tau {:+.3} {:+.3}",
                tr.t, tr.nu[0], tr.nu[1], tr.nu[2], tr.eta[2], fb.0, fb.1, s9[3], s9[4], s9[5], s9[2], efb.0, efb.1, s9[8], e.force_std(), tr.tau[0], tr.tau[1]);
        }
    }
    Ok(())
}
