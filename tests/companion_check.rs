//! `holdfast check`, the real binary against the in-process SITL over TCP: ready on the
//! default SITL (exit 0); with RC_OVERRIDE_TIME = 0 it refuses, names the parameter and exits
//! non-zero.

use std::process::Command;

use holdfast_sitl::{Sitl, SitlConfig};

async fn check_against(rc_override_time: f64) -> (bool, String) {
    let mut c = SitlConfig::for_tests();
    c.links.udp = String::new();
    c.sim.speedup = 5.0;
    c.autopilot.rc_override_time = rc_override_time;
    let sitl = Sitl::spawn(c).await.unwrap();
    let addr = format!("tcpout:{}", sitl.tcp_addr().unwrap());
    let out = tokio::task::spawn_blocking(move || {
        Command::new(env!("CARGO_BIN_EXE_holdfast"))
            .args(["check", "--timeout", "20", "--address", &addr])
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    sitl.shutdown().await;
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

#[tokio::test]
async fn check_is_ready_on_the_default_sitl() {
    let (ok, text) = check_against(3.0).await;
    assert!(ok, "{text}");
    assert!(text.contains("ready"), "{text}");
    assert!(
        text.lines()
            .any(|l| l.contains("RC_OVERRIDE_TIME") && l.contains(" ok")),
        "{text}"
    );
}

#[tokio::test]
async fn check_refuses_when_overrides_are_disabled() {
    let (ok, text) = check_against(0.0).await;
    assert!(!ok, "{text}");
    assert!(
        text.lines()
            .any(|l| l.contains("RC_OVERRIDE_TIME") && l.contains("refuse")),
        "{text}"
    );
    assert!(
        text.contains("would refuse to hold: RC_OVERRIDE_TIME 0"),
        "{text}"
    );
}
