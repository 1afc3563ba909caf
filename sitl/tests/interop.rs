//! Interoperability with real MAVLink ground-station software against the `holdfast-sitl`
//! binary over TCP: `interop/gcs_basic.py` (pymavlink, sysid 255) runs the whole acceptance
//! flow, `interop/qgc_connect.py` does what QGroundControl does at connect, MAVProxy
//! connects, detects the Rover, fetches every parameter and arms, and MAVSDK (over UDP) reads
//! version and parameters, requires health all ok, arms and holds. Needs the
//! venv made by `scripts/python-env.sh`; without it these tests FAIL (they do not skip),
//! saying what to run.

use std::path::Path;
use std::time::{Duration, Instant};

use holdfast_testkit::{
    key_file, python_imports, run_peer, scratch_dir, start_mavproxy, stdout_lines, venv_python,
    SitlProcess,
};

const PEER_LIMIT: Duration = Duration::from_secs(240);

/// The binary on a free TCP port (exact sensors, then `sets`); returns it and `host:port`.
fn start_sitl(speedup: f64, sets: &[String]) -> (SitlProcess, String) {
    let sitl = SitlProcess::tcp(
        Path::new(env!("CARGO_BIN_EXE_holdfast-sitl")),
        speedup,
        sets,
    );
    let tcp = sitl.addr("tcp");
    (sitl, tcp)
}

#[test]
fn mavproxy_detects_rover_fetches_parameters_and_arms() {
    let py = venv_python();
    let (_sitl, tcp) = start_sitl(1.0, &[]);
    let dir = scratch_dir("mavproxy");
    let args = ["--non-interactive", "--cmd=arm throttle"];
    let mut child = start_mavproxy(&py, &tcp, &args, &dir, false);
    let rx = stdout_lines(&mut child.0);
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
    let (_sitl, tcp) = start_sitl(10.0, &[]);
    let stdout = run_peer(
        &py,
        "sitl/tests/interop/gcs_basic.py",
        ["--connect", &format!("tcp:{tcp}")],
        PEER_LIMIT,
    );
    println!("{stdout}");
}

/// MAVSDK (C++ library via the `mavsdk` Python package) over UDP: version, identification,
/// typed parameters, health all ok (every field of MAVSDK's `Health`, from the SYS_STATUS
/// sensor bits of `telemetry::build`, GPS_RAW_INT, HOME_POSITION), arm, HOLD.
#[test]
fn mavsdk_reads_version_and_typed_parameters_arms_and_holds() {
    let py = venv_python();
    assert!(
        python_imports(&py, "mavsdk.asyncio"),
        "mavsdk is not importable: run scripts/python-env.sh"
    );
    let sitl = SitlProcess::start(
        Path::new(env!("CARGO_BIN_EXE_holdfast-sitl")),
        ["--tcp", "", "--udp", "127.0.0.1:0", "--speedup", "5"],
    );
    let udp = sitl.addr("udp");
    let stdout = run_peer(
        &py,
        "sitl/tests/interop/mavsdk_connect.py",
        ["--connect", &format!("udpout://{udp}")],
        PEER_LIMIT,
    );
    println!("{stdout}");
}

/// What QGroundControl does at connect, scripted with pymavlink (`interop/qgc_connect.py`)
/// over TCP: GCS HEARTBEAT, REQUEST_MESSAGE AUTOPILOT_VERSION and HOME_POSITION, the whole
/// parameter list by index with the count checked, mission / fence / rally download, a
/// TIMESYNC round, then a fence and rally upload and download. Each step has a timeout and a
/// failure names the step.
#[test]
fn qgroundcontrol_connect_sequence() {
    let py = venv_python();
    let (_sitl, tcp) = start_sitl(10.0, &[]);
    let params = holdfast_sitl::params::TABLE.len().to_string();
    let stdout = run_peer(
        &py,
        "sitl/tests/interop/qgc_connect.py",
        [
            "--connect",
            &format!("tcp:{tcp}"),
            "--params",
            &params,
            "--step-timeout",
            "10",
        ],
        PEER_LIMIT,
    );
    println!("{stdout}");
}

/// MAVLink 2 signing against a real peer: `interop/signing.py` (pymavlink
/// `setup_signing(key, sign_outgoing=True)`) arms the SITL with the key, and without the
/// key, with a wrong key or replaying a captured signed frame it obeys nothing.
#[test]
fn pymavlink_signing_key_obeyed_others_not() {
    let py = venv_python();
    let dir = scratch_dir("sitl-signing");
    let hex = "00112233445566778899aabbccddeeff0123456789abcdeffedcba9876543210";
    let key_file = key_file(&dir, "signing.key", hex);
    let (_sitl, tcp) = start_sitl(
        5.0,
        &[format!("links.signing_key_file={}", key_file.display())],
    );
    run_peer(
        &py,
        "sitl/tests/interop/signing.py",
        ["--connect", &format!("tcp:{tcp}"), "--key", hex],
        PEER_LIMIT,
    );
    assert!(
        dir.join("signing.key.timestamp").exists(),
        "timestamp state kept"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
