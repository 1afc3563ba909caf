//! The `holdfast-sitl` binary refuses bad configuration with a message naming the key.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_holdfast-sitl"))
        .args(args)
        .env("RUST_LOG", "error")
        .output()
        .expect("run holdfast-sitl");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_values_and_keys_are_named() {
    let (code, err) = run(&["--set", "sim.rate_hz=-1", "--tcp", "", "--udp", ""]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("sim.rate_hz"), "{err}");
    let (code, err) = run(&["--set", "environment.forse_n=3"]);
    assert_eq!(code, 2);
    assert!(err.contains("forse_n"), "{err}");
    let (code, err) = run(&["--speedup=-3"]);
    assert_eq!(code, 2);
    assert!(err.contains("sim.speedup"), "{err}");
    let (code, err) = run(&["--tcp", "nowhere:xx"]);
    assert_eq!(code, 2);
    assert!(err.contains("links.tcp"), "{err}");
    let (code, err) = run(&["--home", "91,0"]);
    assert_eq!(code, 2);
    assert!(err.contains("sim.home_lat_deg"), "{err}");
    let (code, err) = run(&["--config", "/nonexistent/sitl.toml"]);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent/sitl.toml"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn shipped_config_prints_back() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap();
    let cfg = root.join("config/sitl.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_holdfast-sitl"))
        .arg("--config")
        .arg(&cfg)
        .args(["--print-config", "--set", "environment.force_n=12.5"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let c = holdfast_sitl::SitlConfig::from_toml(&text).unwrap();
    assert_eq!(c.environment.force_n, 12.5);
    assert_eq!(c.sim.home_lat_deg, 42.3555);
}

#[test]
fn dataflash_flag_sets_the_log_and_a_bad_path_is_named() {
    let out = Command::new(env!("CARGO_BIN_EXE_holdfast-sitl"))
        .args(["--dataflash", "/tmp/x y.bin", "--print-config"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let c = holdfast_sitl::SitlConfig::from_toml(&String::from_utf8_lossy(&out.stdout)).unwrap();
    assert_eq!(c.sim.dataflash_log, "/tmp/x y.bin");
    let (code, err) = run(&[
        "--dataflash",
        "/nonexistent/dir/log.bin",
        "--tcp",
        "127.0.0.1:0",
        "--udp",
        "",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("DataFlash log /nonexistent/dir/log.bin"),
        "{err}"
    );
}
