//! `holdfast simulate` and `holdfast lqr` as a user runs them: the real binary, real files.

use std::path::PathBuf;
use std::process::{Command, Output};

fn holdfast() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_holdfast"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

#[track_caller]
fn succeeded(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn tmp(name: &str) -> PathBuf {
    holdfast_testkit::scratch_dir(&format!("cli-{name}"))
}

#[cfg(feature = "sim")]
#[test]
fn simulate_writes_csv_and_plots() {
    let dir = tmp("sim");
    let csv = dir.join("run.csv");
    let out = holdfast()
        .args(["simulate", "--config", "config/paper.toml", "--csv"])
        .arg(&csv)
        .arg("--plots")
        .arg(dir.join("plots"))
        .output()
        .unwrap();
    succeeded(&out);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,x,y,psi,u,v,r,tau_x,tau_y,z2_inf,lyapunov_v,mcc_on"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(
        rows.len(),
        501,
        "one row per 0.1 s controller step over 50 s"
    );
    assert!(rows.iter().all(|r| r.len() == 12));
    let first = &rows[0];
    assert_eq!((first[1], first[2]), (-2.0, -1.0));
    let last = rows.last().unwrap();
    assert!(
        (last[1] - 0.011).hypot(last[2] - 0.092) < 0.03,
        "final {last:?}"
    );
    assert!(rows.iter().any(|r| r[11] == 1.0) && last[11] == 0.0);
    for name in ["trajectory.png", "inputs.png", "lyapunov.png"] {
        let bytes = std::fs::read(dir.join("plots").join(name)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{name}");
        assert!(bytes.len() > 10_000, "{name} is suspiciously small");
    }
}

/// Without the `sim` feature (a deployed build) there is no plotters: `--plots` says so.
#[cfg(not(feature = "sim"))]
#[test]
fn plots_without_the_sim_feature_are_refused() {
    let dir = tmp("noplots");
    let out = holdfast()
        .args(["simulate", "--plots"])
        .arg(dir.join("plots"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("built without the sim feature"), "{err}");
    assert!(!dir.join("plots").exists());
}

#[test]
fn simulate_accepts_scenario_flags() {
    let dir = tmp("flags");
    let csv = dir.join("run.csv");
    let out = holdfast()
        .args([
            "simulate",
            "--start",
            "3,-4,-2.5",
            "--goal",
            "1,1,0.5",
            "--duration",
            "5",
            "--csv",
        ])
        .arg(&csv)
        .output()
        .unwrap();
    succeeded(&out);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 52);
    assert!(text
        .lines()
        .nth(1)
        .unwrap()
        .starts_with("0.000,3.000000,-4.000000,-2.500000"));
}

#[test]
fn lqr_json_prints_the_2x6_gain() {
    let out = holdfast()
        .args(["lqr", "--config", "config/paper.toml", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let k = v["k"].as_array().unwrap();
    assert_eq!(k.len(), 2);
    for row in k {
        assert_eq!(row.as_array().unwrap().len(), 6);
        assert_eq!(row[4].as_f64().unwrap(), 0.0, "z2 column is zero");
    }
    // K_z1 = sqrt(q_z1 / r_x) and K_psi = -sqrt(q_psi / r_y) for the paper's decoupled vessel.
    assert!((k[0][3].as_f64().unwrap() - 0.1f64.sqrt()).abs() < 1e-9);
    assert!((k[1][5].as_f64().unwrap() + 1.0).abs() < 1e-9);
}

/// Each bad config must fail with a message naming the key, never a panic.
#[test]
fn bad_configs_name_the_key() {
    let good =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/paper.toml")).unwrap();
    // (case, text replaced, by what, the key the message must name)
    let edits = [
        ("missing", "m22 = 209.0\n", "", "m22"),
        ("wrong type", "a11 = -0.10", "a11 = \"fast\"", "a11"),
        ("unknown", "t_v = 5.0", "t_v = 5.0\nt_w = 1.0", "t_w"),
        ("nan", "a33 = -0.50", "a33 = nan", "vessel.a33"),
        ("zero b1", "b1 = 0.20", "b1 = 0.0", "vessel.b1"),
        (
            "bad tolerance",
            "z2_tol2 = 0.2",
            "z2_tol2 = 0.05",
            "mcc.z2_tol2",
        ),
    ];
    let mut cases: Vec<(&str, String, &str)> = edits
        .iter()
        .map(|&(name, from, to, key)| (name, good.replace(from, to), key))
        .collect();
    let no_vessel = good[good.find("[lqr]").unwrap()..].to_string();
    cases.push(("no vessel", no_vessel, "missing section [vessel]"));
    let env = format!("{good}\n[environment]\nforce_n = 2.0\n");
    cases.push(("unknown section", env, "environment"));
    let dir = tmp("bad");
    for (name, text, key) in cases {
        assert_ne!(text, good, "{name}: the replacement did not apply");
        let path = dir.join(format!("{}.toml", name.replace(' ', "_")));
        std::fs::write(&path, text).unwrap();
        for cmd in ["simulate", "lqr"] {
            let out = holdfast()
                .args([cmd, "--config"])
                .arg(&path)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{name}/{cmd} succeeded");
            assert_eq!(out.status.code(), Some(1), "{name}/{cmd}: {err}");
            assert!(
                err.contains(key),
                "{name}/{cmd}: message does not name `{key}`: {err}"
            );
            assert!(!err.contains("panicked"), "{name}/{cmd}: {err}");
        }
    }
    let out = holdfast()
        .args(["simulate", "--config", "/nonexistent.toml"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.toml"));
}
