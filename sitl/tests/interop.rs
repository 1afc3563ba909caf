//! pymavlink interoperability: `interop/gcs_basic.py` (a ground station, sysid 255) against
//! the real `holdfast-sitl` binary over TCP. Needs the venv made by `scripts/python-env.sh`;
//! without it this test FAILS (it does not skip), saying what to run.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Kill(Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn venv_python() -> PathBuf {
    let py = workspace().join(".venv/bin/python");
    let hint = "run scripts/python-env.sh (creates ./.venv with requirements-test.txt)";
    assert!(py.exists(), "{} is missing: {hint}", py.display());
    let ok = Command::new(&py)
        .args(["-c", "import pymavlink"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(
        ok,
        "pymavlink is not importable from {}: {hint}",
        py.display()
    );
    py
}

#[test]
fn pymavlink_ground_station_flow() {
    let py = venv_python();
    let mut sitl = Kill(
        Command::new(env!("CARGO_BIN_EXE_holdfast-sitl"))
            .args(["--tcp", "127.0.0.1:0", "--udp", "", "--speedup", "10"])
            .args([
                "--set",
                "sensors.gps_noise_m=0",
                "--set",
                "sensors.compass_noise_deg=0",
            ])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .expect("start holdfast-sitl"),
    );
    let mut line = String::new();
    BufReader::new(sitl.0.stdout.take().unwrap())
        .read_line(&mut line)
        .expect("ready line");
    let tcp = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix("tcp="))
        .unwrap_or_else(|| panic!("no tcp address in {line:?}"))
        .to_string();
    let script = workspace().join("sitl/tests/interop/gcs_basic.py");
    let mut child = Command::new(&py)
        .arg(&script)
        .args(["--connect", &format!("tcp:{tcp}")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start python");
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(240) {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "gcs_basic.py did not finish in 240 s:\n{}",
                String::from_utf8_lossy(&out.stdout)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}\n{stderr}");
    assert!(
        out.status.success() && stdout.contains("PASS"),
        "gcs_basic.py failed:\n{stdout}\n{stderr}"
    );
}
