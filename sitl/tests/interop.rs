//! Interoperability with real MAVLink ground-station software against the `holdfast-sitl`
//! binary over TCP: `interop/gcs_basic.py` (pymavlink, sysid 255) runs the whole acceptance
//! flow, `interop/qgc_connect.py` does what QGroundControl does at connect, MAVProxy
//! connects, detects the Rover, fetches every parameter and arms, and MAVSDK (over UDP) reads
//! version and parameters, requires health all ok, arms and holds. Needs the
//! venv made by `scripts/python-env.sh`; without it these tests FAIL (they do not skip),
//! saying what to run.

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

/// Start the binary on a free TCP port; returns the process and `host:port`.
fn start_sitl(speedup: &str) -> (Kill, String) {
    start_sitl_with(speedup, &[])
}

/// [`start_sitl`] with more `--set` overrides.
fn start_sitl_with(speedup: &str, sets: &[String]) -> (Kill, String) {
    let mut sitl = Kill(
        Command::new(env!("CARGO_BIN_EXE_holdfast-sitl"))
            .args(["--tcp", "127.0.0.1:0", "--udp", "", "--speedup", speedup])
            .args(sets.iter().flat_map(|s| ["--set", s.as_str()]))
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
    (sitl, tcp)
}

#[test]
fn mavproxy_detects_rover_fetches_parameters_and_arms() {
    let py = venv_python();
    let mavproxy = py.with_file_name("mavproxy.py");
    assert!(
        mavproxy.exists(),
        "{} is missing: run scripts/python-env.sh",
        mavproxy.display()
    );
    let (_sitl, tcp) = start_sitl("1");
    // MAVProxy writes mav.tlog and mav.parm to its working directory.
    let dir = std::env::temp_dir().join(format!("holdfast-mavproxy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut child = Kill(
        Command::new(&py)
            .arg(&mavproxy)
            .arg(format!("--master=tcp:{tcp}"))
            .args(["--non-interactive", "--cmd=arm throttle"])
            .current_dir(&dir)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start mavproxy"),
    );
    let (tx, rx) = std::sync::mpsc::channel();
    let out = child.0.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let want_params = format!("Received {} parameters", holdfast_sitl::params::TABLE.len());
    let mut seen = Vec::new();
    let (mut detected, mut params, mut armed) = (false, false, false);
    let deadline = Instant::now() + Duration::from_secs(120);
    while !(detected && params && armed) {
        let left = deadline.saturating_duration_since(Instant::now());
        let Ok(line) = rx.recv_timeout(left) else {
            panic!(
                "MAVProxy did not finish start-up; output:\n{}",
                seen.join("\n")
            );
        };
        detected |= line.contains("Detected vehicle 1:1");
        params |= line.contains(&want_params);
        armed |= line.trim() == "ARMED";
        seen.push(line);
    }
    let text = seen.join("\n");
    assert!(
        text.contains("Mode MANUAL"),
        "MAVProxy did not see Rover MANUAL:\n{text}"
    );
    drop(child);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pymavlink_ground_station_flow() {
    let py = venv_python();
    let (_sitl, tcp) = start_sitl("10");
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

/// MAVSDK (C++ library via the `mavsdk` Python package) over UDP: version, identification,
/// typed parameters, health all ok (every field of MAVSDK's `Health`, from the SYS_STATUS
/// sensor bits of `telemetry::build`, GPS_RAW_INT, HOME_POSITION), arm, HOLD.
#[test]
fn mavsdk_reads_version_and_typed_parameters_arms_and_holds() {
    let py = venv_python();
    let ok = Command::new(&py)
        .args(["-c", "import mavsdk.asyncio"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(ok, "mavsdk is not importable: run scripts/python-env.sh");
    let mut sitl = Kill(
        Command::new(env!("CARGO_BIN_EXE_holdfast-sitl"))
            .args(["--tcp", "", "--udp", "127.0.0.1:0", "--speedup", "5"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .expect("start holdfast-sitl"),
    );
    let mut line = String::new();
    BufReader::new(sitl.0.stdout.take().unwrap())
        .read_line(&mut line)
        .expect("ready line");
    let udp = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix("udp="))
        .unwrap_or_else(|| panic!("no udp address in {line:?}"))
        .to_string();
    let script = workspace().join("sitl/tests/interop/mavsdk_connect.py");
    let out = Command::new(&py)
        .arg(&script)
        .args(["--connect", &format!("udpout://{udp}")])
        .output()
        .expect("run mavsdk_connect.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success() && stdout.contains("PASS"),
        "mavsdk_connect.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// What QGroundControl does at connect, scripted with pymavlink (`interop/qgc_connect.py`)
/// over TCP: GCS HEARTBEAT, REQUEST_MESSAGE AUTOPILOT_VERSION and HOME_POSITION, the whole
/// parameter list by index with the count checked, mission / fence / rally download, a
/// TIMESYNC round, then a fence and rally upload and download. Each step has a timeout and a
/// failure names the step.
#[test]
fn qgroundcontrol_connect_sequence() {
    let py = venv_python();
    let (_sitl, tcp) = start_sitl("10");
    let script = workspace().join("sitl/tests/interop/qgc_connect.py");
    let out = Command::new(&py)
        .arg(&script)
        .args(["--connect", &format!("tcp:{tcp}")])
        .args(["--params", &holdfast_sitl::params::TABLE.len().to_string()])
        .args(["--step-timeout", "10"])
        .output()
        .expect("run qgc_connect.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success() && stdout.contains("PASS"),
        "qgc_connect.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// MAVLink 2 signing against a real peer: `interop/signing.py` (pymavlink
/// `setup_signing(key, sign_outgoing=True)`) arms the SITL with the key, and without the
/// key, with a wrong key or replaying a captured signed frame it obeys nothing.
#[test]
fn pymavlink_signing_key_obeyed_others_not() {
    let py = venv_python();
    let dir = std::env::temp_dir().join(format!("holdfast-sitl-signing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key_file = dir.join("signing.key");
    let hex = "00112233445566778899aabbccddeeff0123456789abcdeffedcba9876543210";
    std::fs::write(&key_file, hex).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key_file, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    let (_sitl, tcp) = start_sitl_with(
        "5",
        &[format!("links.signing_key_file={}", key_file.display())],
    );
    let script = workspace().join("sitl/tests/interop/signing.py");
    let out = Command::new(&py)
        .arg(&script)
        .args(["--connect", &format!("tcp:{tcp}"), "--key", hex])
        .output()
        .expect("run signing.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("PASS"),
        "signing.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        dir.join("signing.key.timestamp").exists(),
        "timestamp state kept"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
