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

/// The paper's `[vessel]` section, which every boat's file must give.
const VESSEL: &str = "[vessel]\na11 = -0.10\na22 = -0.17\na23 = 0.0\na32 = 0.0\na33 = -0.50\n\
                      b1 = 0.20\nb2 = 0.11\nb3 = -0.18\nm11 = 145.0\nm22 = 209.0\nm33 = 163.0\n";

/// A config file of `[vessel]` and `text`.
fn temp_config(name: &str, text: &str) -> std::path::PathBuf {
    temp_file(name, &format!("{VESSEL}{text}"))
}

fn temp_file(name: &str, text: &str) -> std::path::PathBuf {
    let p = holdfast_testkit::scratch_dir("cli").join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn missing_vessel_is_named() {
    let p = temp_file("novessel.toml", "[engage]\nstale_limit_s = 0.5\n");
    let (ok, text) = run(&["--config", p.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        text.contains("missing section [vessel]") && text.contains("novessel.toml"),
        "{text}"
    );
}

#[test]
fn unknown_section_is_named() {
    // The SITL's [environment] (true forces) is not a companion section.
    let p = temp_config("section.toml", "[environment]\nforce_n = 3.0\n");
    let (ok, text) = run(&["--config", p.to_str().unwrap()]);
    assert!(!ok);
    assert!(text.contains("environment"), "{text}");
}

#[test]
fn set_overrides_any_key_and_is_checked() {
    let p = temp_config("set.toml", "[engage]\nstale_limit_s = 0.5\n");
    for (set, key) in [
        ("engage.stale_limit_s=-2", "engage.stale_limit_s"),
        ("vessel.b1=0", "vessel.b1"),
        ("engage.stale_limt_s=1", "stale_limt_s"),
        ("link.address=tcp:1:2", "link.address"),
        ("stale_limit_s=1", "section.key=value"),
    ] {
        let (ok, text) = run(&["--config", p.to_str().unwrap(), "--set", set]);
        assert!(!ok, "{set}");
        assert!(text.contains(key), "{set}: {text}");
    }
    // The specific flags go through the same path, after --set.
    let (ok, text) = run(&[
        "--set",
        "engage.stale_limit_s=1",
        "--stale-limit=-3",
        "--address",
        "udpin:127.0.0.1:1",
    ]);
    assert!(!ok);
    assert!(
        text.contains("engage.stale_limit_s") && text.contains("-3"),
        "{text}"
    );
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
