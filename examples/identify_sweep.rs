//! Issue 12's identification over many runs, for choosing the fit: `cargo run --release --features
//! sim --example identify_sweep -- [SEEDS] [--truth|--bin] [--table]` (SEEDS like 1-10, the
//! default). Each of the four truth hulls of `tests/scenario_identify.rs` is driven by a 5-minute
//! `identify --run` on the lock-step harness (default sensor noise, 0.3 m GPS wander, the seed also
//! that of the random-steering leg) once per seed; the recorded log (with `--truth`: the hull's own
//! velocities and servo PWM instead, what the manoeuvre excites without the sensors; with `--bin`:
//! the SITL's DataFlash log of the run) is fitted and the errors against the truth printed: worst
//! relative error of a11 a22 a33 b1 b2 b3, worst absolute error of a23 a32, the estimate kept, and
//! the same for the equation-error and output-error candidates. One run takes a fraction of a
//! second: a single run per hull (the tests) is a sample of this spread, not its centre. Ends with
//! each hull's count within the issue's bounds, its median errors, and how its errors compare with
//! the fit's reported standard deviations (median |error| / std over the eight parameters and
//! drives, and the share within 2 std: about 0.67 and 95 % if calibrated).
use holdfast::identify::{identify, parse_log};
use holdfast::lockstep::hulls::identify_hulls;
use holdfast::lockstep::identify::{fit_options, guided, run_guided, ParamErrors};
use holdfast_core::ident::{theta_of, Param};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |f: &str| args.iter().any(|a| a == f);
    let (truth_side, table, bin) = (flag("--truth"), flag("--table"), flag("--bin"));
    let seeds = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .cloned()
        .unwrap_or_else(|| "1-10".into());
    let (a, b) = seeds.split_once('-').unwrap_or((&seeds, &seeds));
    let (a, b): (u64, u64) = (a.parse()?, b.parse()?);
    let opts = fit_options();
    let mut worst = (0.0f64, 0.0f64);
    let mut pass = 0;
    let mut n = 0;
    let mut per_hull = Vec::new();
    for (name, truth) in identify_hulls() {
        let (mut hull_pass, mut rel, mut coupling) = (0, Vec::new(), Vec::new());
        let mut z: Vec<f64> = Vec::new();
        for seed in a..=b {
            let mut s = guided(seed, truth, 300.0);
            s.companion.identify.seed = seed;
            let Some(run) = run_guided(&s, 340.0)? else {
                println!("{name} s{seed}: no result");
                continue;
            };
            let truth_log = if truth_side {
                Some(run.truth_log())
            } else if bin {
                Some(parse_log(&run.bin)?)
            } else {
                None
            };
            let log = truth_log.as_ref().unwrap_or(&run.result.log);
            match identify(log, &opts) {
                Ok(fit) => {
                    let e = ParamErrors::of(&truth, &fit.vessel);
                    let ee = ParamErrors::of(&truth, &fit.candidates().equation_error);
                    let oe = ParamErrors::of(&truth, &fit.candidates().output_error);
                    println!(
                        "  EE {:5.1} % {:.4}   OE {:5.1} % {:.4}",
                        100.0 * ee.worst_rel,
                        ee.coupling,
                        100.0 * oe.worst_rel,
                        oe.coupling
                    );
                    n += 1;
                    if e.within_issue() {
                        pass += 1;
                        hull_pass += 1;
                    }
                    // Each model parameter's error in units of its reported standard
                    // deviation (the constant force has no truth to compare with).
                    let theta = theta_of(&truth, (0.0, 0.0));
                    for r in &fit.report.params {
                        let i = Param::ALL.iter().position(|p| p.name() == r.name);
                        if let Some(i) = i.filter(|&i| i < Param::ForceEast as usize) {
                            z.push(((r.value - theta[i]) / r.std).abs());
                        }
                    }
                    rel.push(e.worst_rel);
                    coupling.push(e.coupling);
                    worst = (worst.0.max(e.worst_rel), worst.1.max(e.coupling));
                    if table {
                        println!("{}", fit.report.table());
                    }
                    println!(
                        "{:<8} s{seed}: worst {:5.1} % ({:<3})  coupling {:.4}  kept {}",
                        name.split(' ').next().unwrap_or(name),
                        100.0 * e.worst_rel,
                        e.worst,
                        e.coupling,
                        fit.report.chosen
                    );
                }
                Err(e) => println!("{name} s{seed}: {e}"),
            }
        }
        let covered = z.iter().filter(|z| **z <= 2.0).count() as f64 / z.len().max(1) as f64;
        let zs = (median(z), covered);
        per_hull.push((
            name,
            hull_pass,
            rel.len(),
            median(rel),
            median(coupling),
            zs,
        ));
    }
    for (name, p, of, rel, coupling, (z, covered)) in per_hull {
        println!(
            "{name}: {p} of {of} within 10 % and 0.02; median worst {:.1} %, coupling {:.4}; \
             error / reported std: median {z:.2}, within 2 std {:.0} %",
            100.0 * rel,
            coupling,
            100.0 * covered
        );
    }
    println!(
        "within 10 % and 0.02: {pass} of {n}; worst {:.1} % and {:.4}",
        100.0 * worst.0,
        worst.1
    );
    Ok(())
}

fn median(mut x: Vec<f64>) -> f64 {
    x.sort_by(f64::total_cmp);
    match x.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => x[n / 2],
        n => 0.5 * (x[n / 2 - 1] + x[n / 2]),
    }
}
