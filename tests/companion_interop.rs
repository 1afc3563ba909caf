//! A pymavlink ground station (`tests/interop/gcs_hold.py`) drives holdfast's flow against the
//! real `holdfast` binary and the SITL: press HOLD, read STATUSTEXT and NAMED_VALUE_FLOAT,
//! change a holdfast parameter, disengage. The SITL is the `holdfast-sitl` binary when it has
//! been built next to `holdfast` (a workspace build), else the same SITL in this process over
//! loopback. Needs `./.venv` from `scripts/python-env.sh`: without it this test FAILS, saying
//! what to run.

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

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn venv_python() -> PathBuf {
    let py = root().join(".venv/bin/python");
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

/// Start the SITL binary if it is there; returns it and its TCP address.
fn sitl_binary() -> Option<(Kill, String)> {
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_holdfast"))
        .parent()?
        .join("holdfast-sitl");
    if !bin.exists() {
        return None;
    }
    let mut child = Kill(
        Command::new(&bin)
            .args(["--tcp", "127.0.0.1:0", "--udp", "", "--speedup", "5"])
            .args([
                "--set",
                "sensors.gps_noise_m=0",
                "--set",
                "sensors.gps_vel_noise_m_s=0",
            ])
            .args(["--set", "sensors.compass_noise_deg=0"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .expect("start holdfast-sitl"),
    );
    let mut line = String::new();
    BufReader::new(child.0.stdout.take().unwrap())
        .read_line(&mut line)
        .expect("ready line");
    let tcp = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix("tcp="))
        .unwrap_or_else(|| panic!("no tcp address in {line:?}"))
        .to_string();
    Some((child, tcp))
}

#[test]
fn pymavlink_ground_station_presses_hold_and_tunes_holdfast() {
    let py = venv_python();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let mut in_process = None;
    let (_sitl_bin, tcp) = match sitl_binary() {
        Some((k, tcp)) => (Some(k), tcp),
        None => {
            eprintln!("holdfast-sitl binary not built: using the in-process SITL");
            let mut c = holdfast_sitl::SitlConfig::for_tests();
            c.links.udp = String::new();
            c.sim.speedup = 5.0;
            c.sensors.gps_noise_m = 0.0;
            c.sensors.gps_vel_noise_m_s = 0.0;
            c.sensors.compass_noise_deg = 0.0;
            let sitl = rt
                .block_on(holdfast_sitl::Sitl::spawn(c))
                .expect("SITL starts");
            let tcp = sitl.tcp_addr().unwrap().to_string();
            in_process = Some(sitl);
            (None, tcp)
        }
    };
    let _holdfast = Kill(
        Command::new(env!("CARGO_BIN_EXE_holdfast"))
            .args(["run", "--address", &format!("tcpout:{tcp}")])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .expect("start holdfast"),
    );
    let mut gcs = Command::new(&py)
        .arg(root().join("tests/interop/gcs_hold.py"))
        .args(["--connect", &format!("tcp:{tcp}")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start python");
    let start = Instant::now();
    while gcs.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(300) {
            let _ = gcs.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = gcs.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && stdout.contains("PASS"),
        "gcs_hold.py failed:\n{stdout}\n{stderr}"
    );
    if let Some(s) = in_process {
        rt.block_on(s.shutdown());
    }
}
