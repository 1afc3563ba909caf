//! A pymavlink ground station (`tests/interop/gcs_hold.py`) drives holdfast's flow against the
//! real `holdfast` binary and the SITL: press HOLD, read STATUSTEXT and NAMED_VALUE_FLOAT,
//! change a holdfast parameter, disengage. The SITL is the `holdfast-sitl` binary when it has
//! been built next to `holdfast` (a workspace build), else the same SITL in this process over
//! loopback. Needs `./.venv` from `scripts/python-env.sh`: without it this test FAILS, saying
//! what to run.

mod companion_support;

use std::time::Duration;

use companion_support::{
    holdfast_run, key_file, run_peer, scratch_dir, venv_python, AnySitl, Kill,
};

const PEER_LIMIT: Duration = Duration::from_secs(300);

#[test]
fn pymavlink_ground_station_presses_hold_and_tunes_holdfast() {
    let py = venv_python();
    let sitl = AnySitl::start(&[]);
    let _holdfast = Kill(holdfast_run(&sitl.tcp).spawn().expect("start holdfast"));
    run_peer(
        &py,
        "tests/interop/gcs_hold.py",
        ["--connect", &format!("tcp:{}", sitl.tcp)],
        PEER_LIMIT,
    );
}

/// MAVLink 2 signing end to end: the SITL and holdfast (`[security] require_signed = true`)
/// hold the same key; `sitl/tests/interop/signing.py` (pymavlink `setup_signing`) sends
/// COMMAND_LONG to holdfast's component (1/191): answered with the key; without it, with a
/// wrong key or replayed, nothing answers.
#[test]
fn pymavlink_signed_commands_to_holdfast() {
    let py = venv_python();
    let hex = "00112233445566778899aabbccddeeff0123456789abcdeffedcba9876543210";
    let dir = scratch_dir("interop-signing");
    let sitl_key = key_file(&dir, "sitl.key", hex);
    let holdfast_key = key_file(&dir, "holdfast.key", hex);
    let sitl = AnySitl::start(&[format!("links.signing_key_file={}", sitl_key.display())]);
    let _holdfast = Kill(
        holdfast_run(&sitl.tcp)
            .args(signed(&holdfast_key))
            .spawn()
            .expect("start holdfast"),
    );
    run_peer(
        &py,
        "sitl/tests/interop/signing.py",
        [
            "--connect",
            &format!("tcp:{}", sitl.tcp),
            "--key",
            hex,
            "--target",
            "1/191",
            "--command",
            "version",
        ],
        PEER_LIMIT,
    );
    drop(sitl);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `holdfast run` overrides for a key file and `require_signed`.
fn signed(key: &std::path::Path) -> [String; 4] {
    [
        "--set".into(),
        format!("security.signing_key_file=\"{}\"", key.display()),
        "--set".into(),
        "security.require_signed=true".into(),
    ]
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
    let dir = scratch_dir("signed-hold");
    for keyed in [true, false] {
        let sitl_key = key_file(&dir, &format!("sitl-{keyed}.key"), hex);
        let sitl = AnySitl::start(&[format!("links.signing_key_file={}", sitl_key.display())]);
        let log = dir.join(format!("holdfast-{keyed}.log"));
        let mut cmd = holdfast_run(&sitl.tcp);
        if keyed {
            cmd.args(signed(&key_file(&dir, "holdfast.key", hex)));
        }
        let holdfast = Kill(
            cmd.env("NO_COLOR", "1")
                .stdout(std::fs::File::create(&log).unwrap())
                .stderr(std::fs::File::create(dir.join("stderr.log")).unwrap())
                .spawn()
                .expect("start holdfast"),
        );
        let expect = if keyed { "hold" } else { "ignored" };
        run_peer(
            &py,
            "tests/interop/signed_hold.py",
            [
                "--connect",
                &format!("tcp:{}", sitl.tcp),
                "--key",
                hex,
                "--expect",
                expect,
            ],
            PEER_LIMIT,
        );
        drop(holdfast);
        if !keyed {
            let said = std::fs::read_to_string(&log).unwrap_or_default()
                + &std::fs::read_to_string(dir.join("stderr.log")).unwrap_or_default();
            assert!(
                said.contains("holdfast has no key"),
                "holdfast did not say why:\n{said}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
