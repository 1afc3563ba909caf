//! A pymavlink ground station (`tests/interop/gcs_hold.py`) drives holdfast's flow against the
//! real `holdfast` binary and the SITL: press HOLD, read STATUSTEXT and NAMED_VALUE_FLOAT,
//! change a holdfast parameter, disengage. The SITL is the `holdfast-sitl` binary when it has
//! been built next to `holdfast` (a workspace build), else the same SITL in this process over
//! loopback. Needs `./.venv` from `scripts/python-env.sh`: without it this test FAILS, saying
//! what to run.

mod companion_support;

use companion_support::{root, sitl_binary, sitl_binary_with, venv_python, Kill};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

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

/// MAVLink 2 signing end to end: the SITL and holdfast (`[security] require_signed = true`)
/// hold the same key; `sitl/tests/interop/signing.py` (pymavlink `setup_signing`) sends
/// COMMAND_LONG to holdfast's component (1/191): answered with the key; without it, with a
/// wrong key or replayed, nothing answers.
#[test]
fn pymavlink_signed_commands_to_holdfast() {
    let py = venv_python();
    let hex = "00112233445566778899aabbccddeeff0123456789abcdeffedcba9876543210";
    let dir = std::env::temp_dir().join(format!("holdfast-interop-signing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key = |name: &str| {
        let p = dir.join(name);
        std::fs::write(&p, hex).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        }
        p
    };
    let (sitl_key, holdfast_key) = (key("sitl.key"), key("holdfast.key"));
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let mut in_process = None;
    let (_sitl_bin, tcp) =
        match sitl_binary_with(&[format!("links.signing_key_file={}", sitl_key.display())]) {
            Some((k, tcp)) => (Some(k), tcp),
            None => {
                let mut c = holdfast_sitl::SitlConfig::for_tests();
                c.links.udp = String::new();
                c.sim.speedup = 5.0;
                c.links.signing_key_file = sitl_key.display().to_string();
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
            .args([
                "--set",
                &format!("security.signing_key_file=\"{}\"", holdfast_key.display()),
                "--set",
                "security.require_signed=true",
            ])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .expect("start holdfast"),
    );
    let out = Command::new(&py)
        .arg(root().join("sitl/tests/interop/signing.py"))
        .args(["--connect", &format!("tcp:{tcp}"), "--key", hex])
        .args(["--target", "1/191", "--command", "version"])
        .output()
        .expect("run signing.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("PASS"),
        "signing.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    if let Some(s) = in_process {
        rt.block_on(s.shutdown());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A hold on an autopilot that requires signing, end to end with real sockets: the SITL
/// (binary, else in-process) holds a key; `tests/interop/signed_hold.py` signs with it. With
/// holdfast holding the same key (`require_signed`) HOLD is pressed, holdfast engages and the
/// boat stays within 3 m of the press for 20 s; with holdfast holding none, the SITL drops
/// everything holdfast sends, the boat stays in HOLD and holdfast's log says why.
#[test]
fn a_hold_on_a_sitl_that_requires_signing() {
    let py = venv_python();
    let hex = "a1b2c3d4e5f60718293a4b5c6d7e8f90a1b2c3d4e5f60718293a4b5c6d7e8f90";
    let dir = std::env::temp_dir().join(format!("holdfast-signed-hold-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key = |name: &str| {
        let p = dir.join(name);
        std::fs::write(&p, hex).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        }
        p
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    for keyed in [true, false] {
        let sitl_key = key(&format!("sitl-{keyed}.key"));
        let mut in_process = None;
        let sets = [
            format!("links.signing_key_file={}", sitl_key.display()),
            "sensors.gps_noise_m=0".into(),
            "sensors.gps_vel_noise_m_s=0".into(),
            "sensors.compass_noise_deg=0".into(),
        ];
        let (_sitl_bin, tcp) = match sitl_binary_with(&sets) {
            Some((k, tcp)) => (Some(k), tcp),
            None => {
                let mut c = holdfast_sitl::SitlConfig::for_tests();
                c.links.udp = String::new();
                c.sim.speedup = 5.0;
                c.sensors.gps_noise_m = 0.0;
                c.sensors.gps_vel_noise_m_s = 0.0;
                c.sensors.compass_noise_deg = 0.0;
                c.links.signing_key_file = sitl_key.display().to_string();
                let sitl = rt
                    .block_on(holdfast_sitl::Sitl::spawn(c))
                    .expect("SITL starts");
                let tcp = sitl.tcp_addr().unwrap().to_string();
                in_process = Some(sitl);
                (None, tcp)
            }
        };
        let log = dir.join(format!("holdfast-{keyed}.log"));
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_holdfast"));
        cmd.args(["run", "--address", &format!("tcpout:{tcp}")]);
        if keyed {
            let k = key("holdfast.key");
            cmd.args([
                "--set",
                &format!("security.signing_key_file=\"{}\"", k.display()),
                "--set",
                "security.require_signed=true",
            ]);
        }
        let holdfast = Kill(
            cmd.env("RUST_LOG", "warn")
                .env("NO_COLOR", "1")
                .stdout(std::fs::File::create(&log).unwrap())
                .stderr(std::fs::File::create(dir.join("stderr.log")).unwrap())
                .spawn()
                .expect("start holdfast"),
        );
        let expect = if keyed { "hold" } else { "ignored" };
        let out = Command::new(&py)
            .arg(root().join("tests/interop/signed_hold.py"))
            .args(["--connect", &format!("tcp:{tcp}"), "--key", hex])
            .args(["--expect", expect])
            .output()
            .expect("run signed_hold.py");
        drop(holdfast);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && stdout.contains("PASS"),
            "signed_hold.py --expect {expect} failed:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        if !keyed {
            let said = std::fs::read_to_string(&log).unwrap_or_default()
                + &std::fs::read_to_string(dir.join("stderr.log")).unwrap_or_default();
            assert!(
                said.contains("holdfast has no key"),
                "holdfast did not say why:\n{said}"
            );
        }
        if let Some(s) = in_process {
            rt.block_on(s.shutdown());
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
