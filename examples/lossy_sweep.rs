//! Hold quality with a lossy, slow link over seeds (the numbers behind
//! closing notes; the safety side is `tests/scenario_failsafe.rs`'s spurious-release test).
use holdfast::lockstep::{LinkFaults, Op, Scenario};

fn main() -> anyhow::Result<()> {
    for (loss, lat) in [(0.0, 0.0), (0.1, 0.0), (0.0, 0.1), (0.1, 0.1), (0.3, 0.05)] {
        let mut row = Vec::new();
        for seed in 1..=6 {
            let f = LinkFaults {
                loss,
                latency_s: lat,
                down_until: 0.0,
            };
            let out = Scenario::hold_while_coasting(seed)
                .with_noise()
                .then(0.0, Op::Link(f))
                .run()?;
            match out.hold_metrics(90.0, (0.5, 5.0)) {
                Some(m) if out.status.phase == holdfast::companion::PhaseKind::Engaged => {
                    row.push(format!("{:.2}/{:.1}", m.max_position_m, m.max_heading_deg))
                }
                _ => row.push(format!("{}", out.status.phase)),
            }
        }
        println!(
            "loss {loss:.1} latency {lat:.2} s: worst m/deg per seed {}",
            row.join(" ")
        );
    }
    Ok(())
}
