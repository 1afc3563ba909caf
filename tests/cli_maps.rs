//! `holdfast maps` as a user runs it: the real binary, real files.

use std::path::PathBuf;
use std::process::Command;

fn holdfast() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_holdfast"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn tmp(name: &str) -> PathBuf {
    holdfast_testkit::scratch_dir(&format!("maps-{name}"))
}

const SMALL: [&str; 18] = [
    "--grid",
    "v=-2:2:5",
    "--grid",
    "z2=-180:180:7",
    "--grid",
    "u=-1:1:2",
    "--grid",
    "r=-0.2:0.2:2",
    "--grid",
    "z1=0",
    "--grid",
    "psi=-1:1:2",
    "--grid",
    "x=-20:20:9",
    "--grid",
    "y=-20:20:9",
    "--slices-deg",
    "0,90",
];

fn maps(dir: &PathBuf, threads: &str, plots: bool) -> std::process::Output {
    let mut c = holdfast();
    c.args(["maps", "--config", "config/paper.toml", "--out"])
        .arg(dir)
        .args(SMALL)
        .args(["--threads", threads]);
    if !plots {
        c.arg("--no-plots");
    }
    c.output().unwrap()
}

#[test]
fn maps_are_written_and_the_same_for_the_same_grid() {
    let (a, b) = (tmp("a"), tmp("b"));
    let out = maps(&a, "2", true);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = maps(&b, "1", false);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["roc.csv", "contraction.csv", "manifold.csv"] {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert_eq!(x, y, "{f} differs between two runs (2 and 1 threads)");
    }
    for f in ["roc.png", "contraction.png", "manifold.png"] {
        assert!(std::fs::metadata(a.join(f)).unwrap().len() > 1000, "{f}");
    }
    let roc = std::fs::read_to_string(a.join("roc.csv")).unwrap();
    let rows: Vec<&str> = roc.lines().collect();
    assert_eq!(rows[0], "v,z2,converged,total,fraction");
    assert_eq!(rows.len(), 1 + 5 * 7, "one row per (v, z2) cell");
    let fractions: Vec<f64> = rows[1..]
        .iter()
        .map(|r| r.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    assert!(
        fractions.contains(&1.0) && fractions.iter().any(|f| *f < 1.0),
        "the grid crosses the boundary of the region: {fractions:?}"
    );
    let m = std::fs::read_to_string(a.join("manifold.csv")).unwrap();
    assert_eq!(m.lines().count(), 1 + 2 * 9 * 9);
    assert!(
        m.lines().any(|l| l == "0.000,10,0,0.000000"),
        "the trivial line (X, 0, 0)"
    );
}

#[test]
fn bad_grids_are_refused_with_a_clear_message() {
    for (args, want) in [
        (vec!["--grid", "v=1:0:5"], "v.max"),
        (vec!["--grid", "w=0:1:3"], "unknown axis `w`"),
        (vec!["--grid", "z2=0:1:0"], "z2.n"),
        (vec!["--grid", "u=a:1:3"], "`a` is not a number"),
        (vec!["--slices-deg", "0,north"], "`north`"),
        (vec!["--horizon", "-1"], "predictor.horizon"),
        (vec!["--only", "everything"], "everything"),
    ] {
        let out = holdfast()
            .args(["maps", "--config", "config/paper.toml", "--out"])
            .arg(tmp("bad"))
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

#[cfg(unix)]
#[test]
fn ctrl_c_writes_the_cells_that_are_done_and_says_so() {
    let dir = tmp("int");
    // The 810,000-run grid: tens of seconds on two cores, interrupted after 2 s.
    let child = holdfast()
        .args([
            "maps",
            "--config",
            "config/paper.toml",
            "--only",
            "roc",
            "--no-plots",
        ])
        .args(["--grid", "v=-3:3:100", "--grid", "z2=-200:200:100", "--out"])
        .arg(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(2));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(!out.status.success(), "an interrupted map exits non-zero");
    assert!(stderr.contains("interrupted by Ctrl-C"), "{stderr}");
    let rows = std::fs::read_to_string(dir.join("roc.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(rows > 0 && rows < 10_000, "{rows} cells written");
    assert!(
        stdout.contains(&format!("{rows} of 10000 cells")),
        "the summary counts what was written: {stdout}"
    );
}
