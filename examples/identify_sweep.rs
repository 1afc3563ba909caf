//! Issue 12's identification over many runs, for choosing the fit: `cargo run --release
//! --features sim --example identify_sweep -- [SEEDS] [--truth] [--table]` (SEEDS like 1-10,
//! the default). Each of the four truth hulls of `tests/scenario_identify.rs` is driven by a
//! 5-minute `identify --run` on the lock-step harness (default sensor noise, 0.3 m GPS wander,
//! the seed also that of the random-steering leg) once per seed; the recorded log (with
//! `--truth`: the hull's own velocities and servo PWM instead, what the manoeuvre excites
//! without the sensors) is fitted and the errors against the truth printed: worst relative
//! error of a11 a22 a33 b1 b2 b3, worst absolute error of a23 a32, the estimate kept, and the
//! same for the equation-error and output-error candidates. One run takes a fraction of a
//! second: a single run per hull (the tests) is a sample of this spread, not its centre.
use holdfast::companion::guided::IDENTIFY_COMMAND;
use holdfast::identify::{identify, IdentifyOptions};
use holdfast::lockstep::drive::truth_log;
use holdfast::lockstep::hulls::identify_hulls;
use holdfast::lockstep::{Op, Scenario};
use holdfast_core::model::vessel::VesselParams;
use holdfast_mav::{msg, Address, RoverMode};

fn errors(t: &VesselParams, f: &VesselParams) -> (f64, &'static str, f64) {
    let rel = [
        ("a11", t.a11, f.a11),
        ("a22", t.a22, f.a22),
        ("a33", t.a33, f.a33),
        ("b1", t.b1, f.b1),
        ("b2", t.b2, f.b2),
        ("b3", t.b3, f.b3),
    ]
    .iter()
    .map(|(n, t, f)| (((f - t) / t).abs(), *n))
    .fold((0.0, ""), |a, b| if b.0 > a.0 { b } else { a });
    let abs = (f.a23 - t.a23).abs().max((f.a32 - t.a32).abs());
    (rel.0, rel.1, abs)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |f: &str| args.iter().any(|a| a == f);
    let (truth_side, table) = (flag("--truth"), flag("--table"));
    let seeds = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .cloned()
        .unwrap_or_else(|| "1-10".into());
    let (a, b) = seeds.split_once('-').unwrap_or((&seeds, &seeds));
    let (a, b): (u64, u64) = (a.parse()?, b.parse()?);
    let companion = Address::new(1, 191);
    let p = VesselParams::paper();
    let mut worst = (0.0f64, 0.0f64);
    let mut pass = 0;
    let mut n = 0;
    for (name, truth) in identify_hulls() {
        for seed in a..=b {
            let mut s = Scenario::quiet(seed).with_noise();
            s.sitl.sensors.gps_wander_m = 0.3;
            s.sitl.vessel = truth;
            s.companion.identify.duration_s = 300.0;
            s.companion.identify.seed = seed;
            s.script = vec![
                (1.0, Op::Arm),
                (1.2, Op::Mode(RoverMode::Hold)),
                (
                    3.0,
                    Op::send(msg::command_long(
                        companion,
                        IDENTIFY_COMMAND,
                        [1.0, 0., 0., 0., 0., 0., 0.],
                    )),
                ),
            ];
            s.duration = 320.0;
            let mut sess = s.start()?;
            sess.run_until_cond(340.0, |s| s.h.companion.identifying());
            sess.run_until_cond(340.0, |s| !s.h.companion.identifying());
            let Some(r) = sess.h.companion.take_identify_result() else {
                println!("{name} s{seed}: no result");
                continue;
            };
            let opts = IdentifyOptions {
                actuator: Scenario::quiet(1).sitl.actuator,
                masses: (p.m11, p.m22, p.m33),
                coriolis: true,
                ..IdentifyOptions::default()
            };
            let t_end = sess.t();
            sess.run_until(t_end + 3.0);
            let out = sess.outcome();
            let t0 = r.origin.0;
            let t1 = t0 + r.log.samples.last().map_or(0.0, |x| x.t);
            let truth_log = truth_log(&out.truth, t0, t1);
            let log = if truth_side { &truth_log } else { &r.log };
            match identify(log, &opts) {
                Ok(fit) => {
                    let (rel, which, abs) = errors(&truth, &fit.vessel);
                    let of = |v: &Vec<holdfast::identify::report::ParamReport>| {
                        let g =
                            |n: &str| v.iter().find(|p| p.name == n).map_or(f64::NAN, |p| p.value);
                        VesselParams {
                            a11: g("a11"),
                            a22: g("a22"),
                            a23: g("a23"),
                            a32: g("a32"),
                            a33: g("a33"),
                            b1: g("b1"),
                            b2: g("b2"),
                            b3: g("b3"),
                            ..truth
                        }
                    };
                    let (er, _, ea) = errors(&truth, &of(&fit.report.equation_error));
                    let (or, _, oa) = errors(&truth, &of(&fit.report.output_error));
                    println!(
                        "  EE {:5.1} % {ea:.4}   OE {:5.1} % {oa:.4}",
                        100.0 * er,
                        100.0 * or
                    );
                    n += 1;
                    if rel < 0.10 && abs < 0.02 {
                        pass += 1;
                    }
                    worst = (worst.0.max(rel), worst.1.max(abs));
                    if table {
                        println!("{}", fit.report.table());
                    }
                    println!(
                        "{:<8} s{seed}: worst {:5.1} % ({which:<3})  coupling {abs:.4}  kept {}",
                        name.split(' ').next().unwrap_or(name),
                        100.0 * rel,
                        fit.report.chosen
                    );
                }
                Err(e) => println!("{name} s{seed}: {e}"),
            }
        }
    }
    println!(
        "within 10 % and 0.02: {pass} of {n}; worst {:.1} % and {:.4}",
        100.0 * worst.0,
        worst.1
    );
    Ok(())
}
