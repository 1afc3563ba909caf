//! `holdfast run` refuses a bad configuration or address at start, naming the problem, without
//! trying to connect and without panicking.

use std::process::Command;

fn run(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_holdfast"))
        .arg("run")
        .args(args)
        .output()
        .expect("holdfast runs");
    let text =
        String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout);
    assert!(!text.contains("panicked"), "{text}");
    (out.status.success(), text)
}

fn temp_config(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("holdfast-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn missing_config_file_is_named() {
    let (ok, text) = run(&["--config", "/nonexistent/holdfast.toml"]);
    assert!(!ok);
    assert!(text.contains("/nonexistent/holdfast.toml"), "{text}");
}

#[test]
fn unknown_key_is_named() {
    let p = temp_config("unknown.toml", "[engage]\nstale_limit = 0.5\n");
    let (ok, text) = run(&["--config", p.to_str().unwrap()]);
    assert!(!ok);
    assert!(text.contains("stale_limit"), "{text}");
}

#[test]
fn invalid_value_is_named_with_its_section() {
    let p = temp_config(
        "invalid.toml",
        "[lqr]\nq = [1.0, 0.0, 1.0, 1.0, 10.0]\nr = [0.0, 10.0]\n",
    );
    let (ok, text) = run(&["--config", p.to_str().unwrap()]);
    assert!(!ok);
    assert!(text.contains("lqr.r[0]"), "{text}");
}

#[test]
fn bad_addresses_are_named() {
    for addr in [
        "tcp:127.0.0.1:5760",
        "tcpout:127.0.0.1",
        "udpin:127.0.0.1:70000",
        "5760",
    ] {
        let (ok, text) = run(&["--address", addr]);
        assert!(!ok, "{addr}");
        assert!(
            text.contains("link.address") && text.contains(addr),
            "{addr}: {text}"
        );
    }
}

#[test]
fn flags_override_the_file_and_are_checked() {
    let p = temp_config("ok.toml", "[engage]\nstale_limit_s = 0.5\n");
    let (ok, text) = run(&["--config", p.to_str().unwrap(), "--stale-limit=-1"]);
    assert!(!ok);
    assert!(text.contains("engage.stale_limit_s"), "{text}");
}

#[test]
fn shipped_config_is_valid() {
    let cfg = holdfast::companion::CompanionConfig::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/holdfast.toml"
    )))
    .unwrap();
    assert_eq!(cfg.link.sysid, 255);
}
