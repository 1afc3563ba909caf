//! The README's main command, `holdfast demo`, as a user runs it: the real binary, SITL and
//! companion in-process over loopback, a scripted operator pressing HOLD; it must hold and
//! write its plot. The hold is 110 s: after the demo's hard press (turning at speed) holdfast
//! settles 38-75 s later (measured over seven runs at 20x), and the last 30 s are judged.

use std::process::Command;

#[test]
fn demo_holds_and_writes_the_plot() {
    let out_dir = holdfast_testkit::scratch_dir("demo");
    let out = Command::new(env!("CARGO_BIN_EXE_holdfast"))
        .args(["demo", "--speedup", "20", "--hold-seconds", "110", "--out"])
        .arg(&out_dir)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "demo failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("HOLD pressed at"), "{stdout}");
    let plot = out_dir.join("trajectory.png");
    assert!(stdout.contains(&plot.display().to_string()), "{stdout}");
    let png = std::fs::read(&plot).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let csv = std::fs::read_to_string(out_dir.join("truth.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    assert!(
        rows > 940,
        "{rows} truth samples over about 122 s (at most one per 0.1 s)"
    );
}

#[test]
fn demo_refuses_bad_arguments() {
    let out = Command::new(env!("CARGO_BIN_EXE_holdfast"))
        .args(["demo", "--speedup", "nan"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--speedup"));
}
