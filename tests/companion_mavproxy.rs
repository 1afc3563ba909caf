//! MAVProxy (from PyPI) as the ground station, driven through its standard input as a person
//! types, against the real `holdfast` binary and the in-process SITL: the docs' MAVProxy
//! instructions (docs/companion.md) are the ones run here. `set target_component 0` (MAVProxy
//! latches the autopilot's component at connect and prints STATUSTEXT only from it), arm,
//! drive away in MANUAL, `mode HOLD`: holdfast's "HOLD pressed" shows as `AP: holdfast: ...`;
//! `status NAMED_VALUE_FLOAT` shows its named values; `set target_component 191`, `param
//! fetch` / `param set` change one of holdfast's parameters and have another refused; the
//! disengage command leaves the boat in HOLD. Needs `./.venv` from `scripts/python-env.sh`.

mod companion_support;

use companion_support::{
    holdfast_run, scratch_dir, start_mavproxy, stdout_lines, venv_python, Kill,
};
use std::io::Write;
use std::process::ChildStdin;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

struct Console {
    stdin: ChildStdin,
    lines: Receiver<String>,
    seen: Vec<String>,
}

impl Console {
    fn type_line(&mut self, line: &str) {
        writeln!(self.stdin, "{line}").expect("MAVProxy's stdin");
        self.stdin.flush().unwrap();
    }

    /// Wait (at most 60 s) for a line of MAVProxy's output containing `needle`.
    fn expect(&mut self, needle: &str) -> String {
        let deadline = Instant::now() + Duration::from_secs(60);
        if let Some(l) = self.seen.iter().find(|l| l.contains(needle)) {
            return l.clone();
        }
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) => {
                    let hit = l.contains(needle);
                    self.seen.push(l.clone());
                    if hit {
                        return l;
                    }
                }
                Err(_) => panic!(
                    "MAVProxy never printed {needle:?}; its output:\n{}",
                    self.seen.join("\n")
                ),
            }
        }
    }
}

#[test]
fn mavproxy_typed_by_hand_sees_holdfast_hold_and_disengage() {
    let py = venv_python();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let mut c = holdfast_sitl::SitlConfig::for_tests();
    c.links.udp = String::new();
    c.sim.speedup = 4.0;
    let sitl = rt
        .block_on(holdfast_sitl::Sitl::spawn(c))
        .expect("SITL starts");
    let tcp = sitl.tcp_addr().unwrap().to_string();
    let _holdfast = Kill(holdfast_run(&tcp).spawn().expect("start holdfast"));
    let dir = scratch_dir("mavproxy-hf");
    let mut child = start_mavproxy(&py, &tcp, &[], &dir, true);
    let lines = stdout_lines(&mut child.0);
    let mut con = Console {
        stdin: child.0.stdin.take().unwrap(),
        lines,
        seen: Vec::new(),
    };
    con.expect("Detected vehicle 1:1");
    con.expect("Detected vehicle 1:191");
    con.type_line("set target_component 0");
    con.type_line("arm throttle");
    con.expect("ARMED");
    con.type_line("mode MANUAL");
    con.type_line("rc 3 1700");
    std::thread::sleep(Duration::from_secs(2));
    con.type_line("rc 3 0");
    con.type_line("mode HOLD");
    con.expect("AP: holdfast: HOLD pressed");
    con.expect("AP: holdfast: engaged in MANUAL");
    std::thread::sleep(Duration::from_secs(1));
    con.type_line("status NAMED_VALUE_FLOAT");
    con.expect("NAMED_VALUE_FLOAT {");
    con.type_line("set target_component 191");
    con.type_line("param fetch");
    con.expect(&format!(
        "Received {} parameters",
        holdfast::companion::params::TABLE.len()
    ));
    con.type_line("param set HF_T_V 8");
    con.expect("AP: holdfast: HF_T_V set");
    con.type_line("param set HF_TAUX_MAX 1000");
    con.expect("AP: holdfast: refused HF_TAUX_MAX");
    // MAVProxy caches the value it asked for; a fetch shows holdfast's.
    con.type_line("param fetch");
    std::thread::sleep(Duration::from_secs(2));
    con.type_line("param show HF_TAUX_MAX");
    let shown = con.expect("HF_TAUX_MAX      ");
    assert!(!shown.contains("1000"), "{shown}");
    con.type_line("set target_component 0");
    con.type_line("module load message");
    std::thread::sleep(Duration::from_millis(500));
    con.type_line("message COMMAND_LONG 1 191 400 0 0 0 0 0 0 0 0");
    con.expect("AP: holdfast: disengaged by command");
    con.expect("Mode HOLD");
    drop(child);
    rt.block_on(sitl.shutdown());
    let _ = std::fs::remove_dir_all(&dir);
}
