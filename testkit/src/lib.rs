//! What the integration tests of holdfast and holdfast-sitl share that is not MAVLink: child
//! processes killed on drop, the `holdfast-sitl` binary started on free ports, the Python
//! venv of the interop peers and scripts run under a wall-clock bound, signing key files.
//! A dev-dependency only; std only, so that it builds in seconds and depends on no crate of
//! the workspace (each crate's own `tests/` keeps its in-process helpers).

use std::ffi::OsStr;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A child process killed (and reaped) when dropped, so a failing test leaves none behind.
#[derive(Debug)]
pub struct Kill(pub Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The workspace's root directory.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("testkit/ is inside the workspace")
        .to_path_buf()
}

/// `--set` overrides for the `holdfast-sitl` binary: exact GPS and compass.
const QUIET_SETS: [&str; 3] = [
    "sensors.gps_noise_m=0",
    "sensors.gps_vel_noise_m_s=0",
    "sensors.compass_noise_deg=0",
];

/// The `--set` overrides of a test's SITL: `speedup`, exact sensors, then `sets` (which may
/// replace any of those: they come last).
pub fn sitl_sets(speedup: f64, sets: &[String]) -> Vec<String> {
    std::iter::once(format!("sim.speedup={speedup}"))
        .chain(QUIET_SETS.map(String::from))
        .chain(sets.iter().cloned())
        .collect()
}

/// A started `holdfast-sitl` binary and the addresses of its ready line
/// (`holdfast-sitl ready tcp=HOST:PORT udp=HOST:PORT`).
#[derive(Debug)]
pub struct SitlProcess {
    pub child: Kill,
    pub ready_line: String,
}

impl SitlProcess {
    /// Start `bin` with `args` (logging at warn) and wait for its ready line.
    pub fn start<S: AsRef<OsStr>>(bin: &Path, args: impl IntoIterator<Item = S>) -> SitlProcess {
        let mut cmd = Command::new(bin);
        cmd.args(args).env("RUST_LOG", "warn");
        SitlProcess::spawn(cmd)
    }

    /// Spawn `cmd` (a `holdfast-sitl` command line) with its stdout piped and wait for its
    /// ready line.
    pub fn spawn(mut cmd: Command) -> SitlProcess {
        let mut child = Kill(
            cmd.stdout(Stdio::piped())
                .spawn()
                .unwrap_or_else(|e| panic!("start {:?}: {e}", cmd.get_program())),
        );
        let mut ready_line = String::new();
        BufReader::new(child.0.stdout.take().expect("stdout is piped"))
            .read_line(&mut ready_line)
            .expect("ready line");
        SitlProcess { child, ready_line }
    }

    /// Start `bin` with TCP on a free loopback port, no UDP and [`sitl_sets`].
    pub fn tcp(bin: &Path, speedup: f64, sets: &[String]) -> SitlProcess {
        let mut args: Vec<String> = ["--tcp", "127.0.0.1:0", "--udp", ""]
            .map(String::from)
            .into();
        for s in sitl_sets(speedup, sets) {
            args.push("--set".into());
            args.push(s);
        }
        SitlProcess::start(bin, args)
    }

    /// The address after `tcp=` (or `udp=`, ...) in the ready line.
    pub fn addr(&self, key: &str) -> String {
        let prefix = format!("{key}=");
        self.ready_line
            .split_whitespace()
            .find_map(|w| w.strip_prefix(prefix.as_str()))
            .unwrap_or_else(|| panic!("no {key} address in {:?}", self.ready_line))
            .to_string()
    }
}

/// `./.venv`'s Python, with pymavlink importable (made by `scripts/python-env.sh`); panics
/// saying what to run when it is not there, so the interop tests fail rather than skip.
pub fn venv_python() -> PathBuf {
    let py = root().join(".venv/bin/python");
    let hint = "run scripts/python-env.sh (creates ./.venv with requirements-test.txt)";
    assert!(py.exists(), "{} is missing: {hint}", py.display());
    assert!(
        python_imports(&py, "pymavlink"),
        "pymavlink is not importable from {}: {hint}",
        py.display()
    );
    py
}

/// Whether `py -c "import <module>"` succeeds.
pub fn python_imports(py: &Path, module: &str) -> bool {
    Command::new(py)
        .args(["-c", &format!("import {module}")])
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

/// The venv's `mavproxy.py`, beside its Python.
pub fn mavproxy(py: &Path) -> PathBuf {
    let mavproxy = py.with_file_name("mavproxy.py");
    assert!(
        mavproxy.exists(),
        "{} is missing: run scripts/python-env.sh",
        mavproxy.display()
    );
    mavproxy
}

/// Run an interop peer (`script`, relative to the workspace root) with `args`; its output,
/// killed after `limit` of wall time. Panics unless it exits 0 and prints PASS (the peers'
/// protocol), with what it printed.
pub fn run_peer<S: AsRef<OsStr>>(
    py: &Path,
    script: &str,
    args: impl IntoIterator<Item = S>,
    limit: Duration,
) -> String {
    let mut child = Command::new(py)
        .arg(root().join(script))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("start {script}: {e}"));
    // Both pipes are drained while the peer runs: one that writes more than a pipe holds
    // would otherwise block until `limit`. A process the peer started may keep a pipe open
    // after it exits, so the text is waited for a bounded time.
    fn drain<R: Read + Send + 'static>(pipe: Option<R>) -> std::sync::mpsc::Receiver<String> {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut bytes);
            }
            let _ = tx.send(String::from_utf8_lossy(&bytes).into_owned());
        });
        rx
    }
    let out_rx = drain(child.stdout.take());
    let err_rx = drain(child.stderr.take());
    let start = Instant::now();
    let mut timed_out = false;
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait for the peer") {
            break st;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            timed_out = true;
            break child.wait().expect("wait for the killed peer");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let text = |rx: std::sync::mpsc::Receiver<String>| {
        rx.recv_timeout(Duration::from_secs(10))
            .unwrap_or_else(|_| "(the pipe stayed open after the peer ended)".into())
    };
    let (stdout, stderr) = (text(out_rx), text(err_rx));
    assert!(
        !timed_out,
        "{script} did not finish in {limit:?}:\n{stdout}\n{stderr}"
    );
    assert!(
        status.success() && stdout.contains("PASS"),
        "{script} failed:\n{stdout}\n{stderr}"
    );
    stdout
}

/// A fresh directory under the system's temp dir, named for the test and this process.
pub fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("holdfast-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    dir
}

/// Write a signing key file (`hex`, 64 hex digits) readable by its owner only, as the
/// signing code requires of a key file.
pub fn key_file(dir: &Path, name: &str, hex: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, hex).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600))
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    }
    p
}

/// MAVProxy (`mavproxy`, see [`mavproxy`]) on `--master=tcp:<tcp>` with `args`, working in
/// `dir` (it writes mav.tlog and mav.parm there), stdout piped, stderr discarded; stdin piped
/// when `typed` (a test types commands), else closed.
pub fn start_mavproxy(py: &Path, tcp: &str, args: &[&str], dir: &Path, typed: bool) -> Kill {
    Kill(
        Command::new(py)
            .arg(mavproxy(py))
            .arg(format!("--master=tcp:{tcp}"))
            .args(args)
            .current_dir(dir)
            .stdin(if typed { Stdio::piped() } else { Stdio::null() })
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start mavproxy"),
    )
}

/// The lines of a child's piped stdout, read on a thread of their own, as they come.
pub fn stdout_lines(child: &mut Child) -> std::sync::mpsc::Receiver<String> {
    let out = child.stdout.take().expect("stdout is piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}
