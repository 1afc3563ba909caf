//! `holdfast identify --run`, the binary, against the in-process SITL (sped up 10x) with a
//! truth hull that is not the paper's: it waits for the arming, drives the guided manoeuvre
//! (its STATUSTEXT progress seen by the ground station), leaves the boat in HOLD, fits and
//! writes a `[vessel]` that `holdfast run`'s configuration loads.

mod companion_support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use companion_support::{holdfast_run, scratch_dir, sitl_config, spawn_sitl, Kill};
use holdfast::companion::CompanionConfig;
use holdfast_core::model::vessel::VesselParams;
use holdfast_mav::gcs::Gcs;
use holdfast_mav::RoverMode;

/// 10x: at 20x a loaded machine's scheduling stalls can pass the 1 s stale limit (50 ms wall).
const SPEEDUP: f64 = 10.0;
/// The stale limit in simulated s: 1 s is 100 ms of wall time at 10x, which a machine running
/// other test suites at once sometimes stalls for (the run then aborts, correctly, "telemetry
/// stale"). With 3 s, one run of `user_2_...` beside a clean-clone build (15 Dec) waited out
/// its 120 s for the completion text; holdfast's stderr was not kept, so that a 300 ms stall
/// aborted it is likely, not shown. The abort paths are tested in lock-step
/// (tests/scenario_identify.rs).
const STALE: [&str; 2] = ["--stale-limit", "6"];

#[test]
fn identify_run_drives_records_fits_and_writes_the_vessel() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let p = VesselParams::paper();
    let truth = VesselParams::paper_scaled([1.5, 1.0, 0.7, 1.3, 1.0, 1.4]);
    let mut c = sitl_config(SPEEDUP);
    c.vessel = truth;
    let sitl = rt.block_on(spawn_sitl(c));
    let tcp = sitl.tcp_addr().unwrap();
    let dir = scratch_dir("identify-run");
    let out = dir.join("vessel.toml");
    let wall = Instant::now();
    let mut holdfast = Kill(
        Command::new(env!("CARGO_BIN_EXE_holdfast"))
            .args(["identify", "--run", "--duration", "120", "--radius", "30"])
            .arg("--out")
            .arg(&out)
            .args(["--address", &format!("tcpout:{tcp}")])
            .args(["--set", "link.reconnect_s=0.2"])
            .args(STALE)
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start holdfast"),
    );
    rt.block_on(async {
        let mut g = Gcs::connect(tcp).await.unwrap();
        // Not armed yet: holdfast waits. Then arm: it starts by itself (the flag's consent).
        tokio::time::sleep(Duration::from_millis(500)).await;
        assert!(!g.saw_text("identify: started"));
        g.arm_accepted().await.unwrap();
        g.wait_text("identify: started, 120 s within 30 m")
            .await
            .unwrap();
        g.wait_text("identify: 25%").await.unwrap();
        g.wait_text("identify: manoeuvre complete").await.unwrap();
        g.wait_text("identify run complete, HOLD").await.unwrap();
        g.wait_mode(Some(RoverMode::Hold)).await.unwrap();
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(s) = holdfast.0.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "holdfast identify did not exit");
        std::thread::sleep(Duration::from_millis(100));
    };
    let stdout = std::io::read_to_string(holdfast.0.stdout.take().unwrap()).unwrap();
    let stderr = std::io::read_to_string(holdfast.0.stderr.take().unwrap()).unwrap();
    eprintln!("{stdout}\nwall time {:.1} s", wall.elapsed().as_secs_f64());
    assert!(status.success(), "{status}: {stdout}\n{stderr}");
    assert!(
        stderr.contains("identify: 50%"),
        "progress on the terminal: {stderr}"
    );
    assert!(stdout.contains("wrote"), "{stdout}");
    // The file is a [vessel] section holdfast run loads (the LQR and predictor accept it).
    let text = std::fs::read_to_string(&out).unwrap();
    let cfg = CompanionConfig::from_toml(&text).expect("holdfast run loads it");
    holdfast_core::control::DpController::new(&cfg.controller).expect("the controller takes it");
    let v = cfg.controller.vessel;
    eprintln!("truth {truth:?}\nfit   {v:?}");
    // The parameters that differ from the paper's are found: each with at most half the
    // paper's model error. Not the 10 %: a 120 s run in real time (10x) on a loaded
    // machine varies from run to run (a33 measured 4-15 % off); the 300 s acceptance runs are
    // the lock-step ones (tests/scenario_identify.rs).
    for (name, t, f, paper) in [
        ("a11", truth.a11, v.a11, p.a11),
        ("a33", truth.a33, v.a33, p.a33),
        ("b1", truth.b1, v.b1, p.b1),
        ("b3", truth.b3, v.b3, p.b3),
    ] {
        assert!(
            (f - t).abs() < 0.5 * (paper - t).abs(),
            "{name}: truth {t}, fit {f}, paper {paper}"
        );
    }
    rt.block_on(sitl.shutdown());
    let _ = std::fs::remove_dir_all(&dir);
}

/// In `holdfast run`, MAV_CMD_USER_2 (param1 = 1) from the ground station starts the guided
/// run; at its end holdfast fits it and writes `identify.out`, and goes on running.
#[test]
fn user_2_in_holdfast_run_drives_the_run_and_writes_identify_out() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let sitl = rt.block_on(spawn_sitl(sitl_config(SPEEDUP)));
    let tcp = sitl.tcp_addr().unwrap();
    let dir = scratch_dir("identify-user2");
    let out = dir.join("from-user-2.toml");
    let mut holdfast = Kill(
        holdfast_run(&tcp.to_string())
            .args(["--set", "identify.duration_s=60"])
            .args(STALE)
            .arg("--set")
            .arg(format!("identify.out={:?}", out.display().to_string()))
            .stderr(Stdio::null())
            .spawn()
            .expect("start holdfast"),
    );
    rt.block_on(async {
        let mut g = Gcs::connect(tcp).await.unwrap();
        let holdfast = holdfast_mav::Address::new(1, 191);
        let cmd = holdfast::companion::guided::IDENTIFY_COMMAND;
        let p = [1.0, 0., 0., 0., 0., 0., 0.];
        g.recv_match("holdfast's HEARTBEAT", |h, m| {
            h.component_id == 191 && matches!(m, holdfast_mav::dialect::MavMessage::HEARTBEAT(_))
        })
        .await
        .unwrap();
        // Disarmed: refused. Armed: accepted, driven, left in HOLD.
        assert_eq!(
            g.command_to(holdfast, cmd, p).await.unwrap(),
            holdfast_mav::dialect::MavResult::MAV_RESULT_DENIED
        );
        g.arm_accepted().await.unwrap();
        // holdfast learns of the arming from the next HEARTBEAT.
        let mut r = None;
        for _ in 0..20 {
            r = Some(g.command_to(holdfast, cmd, p).await.unwrap());
            if r == Some(holdfast_mav::dialect::MavResult::MAV_RESULT_ACCEPTED) {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        assert_eq!(
            r,
            Some(holdfast_mav::dialect::MavResult::MAV_RESULT_ACCEPTED)
        );
        g.wait_text("identify run complete, HOLD").await.unwrap();
        g.wait_mode(Some(RoverMode::Hold)).await.unwrap();
    });
    let deadline = Instant::now() + Duration::from_secs(30);
    while !out.exists() {
        assert!(Instant::now() < deadline, "no {}", out.display());
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(200));
    let text = std::fs::read_to_string(&out).unwrap();
    CompanionConfig::from_toml(&text).expect("holdfast run loads it");
    assert!(holdfast.0.try_wait().unwrap().is_none(), "still running");
    drop(holdfast);
    rt.block_on(sitl.shutdown());
    let _ = std::fs::remove_dir_all(&dir);
}
