//! Memory and idle CPU of the `holdfast-sitl` binary under a flood of senders, measured from
//! `/proc` (Linux only).
//!
//! Measured (debug build, the project's 2 shared cores, 8 runs; docs/sitl.md "Bounds"):
//! VmRSS 7.3-7.5 MiB before, 9.4-10.5 MiB at the peak and after (13.9 MiB peak when the flood
//! was not paced), so growth is 2-3.5 MiB (6.5 unpaced) against a cap of 20 MiB; idle CPU
//! 0-3 ticks per 2 s before and 1-3 after, against a cap of 1.5 x before + 5 ticks. 3-5 % of
//! the paced flood is dropped by the kernel before the SITL reads it.

#![cfg(target_os = "linux")]

use std::collections::HashSet;
use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use holdfast_mav::dialect::*;
use holdfast_testkit::SitlProcess;
use mavlink::MavHeader;

/// Sender ids sent: every (sysid, compid) pair, 65,536 of them, cycled over 200,000
/// HEARTBEATs (a MAVLink address has 16 bits, so 200,000 cannot all be distinct).
const HEARTBEATS: u32 = 200_000;
/// Distinct UDP source ports, each a new UDP peer.
const PORTS: usize = 3_000;
/// RSS growth cap (MiB), peak and after, over the level before the flood.
const RSS_CAP_MIB: f64 = 20.0;
/// Idle CPU after the flood: at most the baseline times this plus `CPU_SLACK_TICKS`.
const CPU_FACTOR: f64 = 1.5;
const CPU_SLACK_TICKS: u64 = 5;
/// Idle measurement window.
const IDLE: Duration = Duration::from_secs(2);
/// UDP peer timeout given to the SITL (s), so that the flood's peers are gone before the idle
/// measurement after it, as they were before.
const PEER_TIMEOUT_S: f64 = 0.3;

fn status_kib(pid: u32, key: &str) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("read status");
    s.lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or_else(|| panic!("no {key} in /proc/{pid}/status"))
}

fn rss_mib(pid: u32) -> f64 {
    status_kib(pid, "VmRSS:") as f64 / 1024.0
}

/// utime + stime, in clock ticks.
fn cpu_ticks(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("read stat");
    // Fields after the command name (which may hold spaces) in parentheses.
    let rest = &s[s.rfind(')').expect("stat comm") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of stat, 12 and 13 after `comm`.
    f[11].parse::<u64>().unwrap() + f[12].parse::<u64>().unwrap()
}

/// Datagrams the kernel dropped on the SITL's UDP socket (the `drops` column of
/// /proc/net/udp), so the report says how much of the flood reached the SITL.
fn udp_drops(port: u16) -> u64 {
    let t = std::fs::read_to_string("/proc/net/udp").expect("read /proc/net/udp");
    let want = format!(":{port:04X}");
    t.lines()
        .skip(1)
        .find(|l| {
            l.split_whitespace()
                .nth(1)
                .is_some_and(|a| a.ends_with(&want))
        })
        .and_then(|l| l.split_whitespace().last()?.parse().ok())
        .unwrap_or(0)
}

fn idle_ticks(pid: u32) -> u64 {
    let t0 = cpu_ticks(pid);
    std::thread::sleep(IDLE);
    cpu_ticks(pid) - t0
}

fn heartbeat(sysid: u8, compid: u8, seq: u8) -> Vec<u8> {
    let mut buf = Vec::with_capacity(32);
    let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let h = MavHeader {
        system_id: sysid.into(),
        component_id: compid,
        sequence: seq,
    };
    mavlink::write_v2_msg(&mut buf, h, &msg).unwrap();
    buf
}

/// 200,000 HEARTBEATs over every (sysid, compid) from one socket and one from each of 3,000
/// source ports: RSS must stay within `RSS_CAP_MIB` of the level before, at the peak
/// (VmHWM and sampled VmRSS) and after, and the CPU time over 2 s of idle after the flood
/// must come back to the idle baseline (within `CPU_FACTOR` and `CPU_SLACK_TICKS`).
#[test]
fn flood_of_senders_and_ports_keeps_memory_and_idle_cpu_bounded() {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_holdfast-sitl"));
    cmd.args(["--tcp", "", "--udp", "127.0.0.1:0", "--speedup", "1"])
        .args([
            "--set",
            &format!("links.udp_peer_timeout_s={PEER_TIMEOUT_S}"),
        ])
        .env("RUST_LOG", "warn")
        .stderr(Stdio::null());
    let mut sitl = SitlProcess::spawn(cmd);
    let pid = sitl.child.0.id();
    let udp: SocketAddr = sitl.addr("udp").parse().unwrap();

    std::thread::sleep(Duration::from_millis(100));
    let idle_before = idle_ticks(pid);
    let rss_before = rss_mib(pid);

    // Sample VmRSS while flooding.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let sampler = std::thread::spawn({
        let stop = stop.clone();
        move || {
            let mut peak = 0f64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                peak = peak.max(rss_mib(pid));
                std::thread::sleep(Duration::from_millis(20));
            }
            peak
        }
    });

    let t0 = Instant::now();
    let one = UdpSocket::bind("127.0.0.1:0").unwrap();
    for i in 0..HEARTBEATS {
        let id = i % 65_536;
        let pkt = heartbeat((id >> 8) as u8, (id & 0xff) as u8, (i / 65_536) as u8);
        one.send_to(&pkt, udp).unwrap();
        // Pace so that most reach the SITL rather than overflow its receive buffer (the
        // unpaced flood lost half of them in the kernel).
        if i % 256 == 255 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let mut ports = HashSet::new();
    let mut k = 0u32;
    while ports.len() < PORTS {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        let port = s.local_addr().unwrap().port();
        if ports.insert(port) {
            s.send_to(&heartbeat((k % 254 + 2) as u8, 190, 0), udp)
                .unwrap();
            k += 1;
        }
        if k % 64 == 63 {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
    let flood = t0.elapsed();
    drop(one);
    let sent = HEARTBEATS as u64 + PORTS as u64;
    // Let the SITL drain and the peers time out.
    std::thread::sleep(Duration::from_secs_f64(PEER_TIMEOUT_S + 0.3));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sampled_peak = sampler.join().unwrap();
    let hwm = status_kib(pid, "VmHWM:") as f64 / 1024.0;
    let peak = sampled_peak.max(hwm);
    let idle_after = idle_ticks(pid);
    let rss_after = rss_mib(pid);
    let drops = udp_drops(udp.port());
    assert!(
        sitl.child.0.try_wait().unwrap().is_none(),
        "holdfast-sitl exited during the flood"
    );
    // Still serving: a new peer gets telemetry.
    let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
    probe
        .set_read_timeout(Some(Duration::from_secs(3)))
        .unwrap();
    probe.send_to(&heartbeat(255, 190, 0), udp).unwrap();
    let mut buf = [0u8; 512];
    let (n, from) = probe
        .recv_from(&mut buf)
        .expect("no telemetry to a new peer after the flood");
    assert!(n > 0 && from == udp, "{n} bytes from {from}");

    let report = format!(
        "flood {flood:.2?} ({sent} datagrams, {drops} dropped by the kernel); RSS before {rss_before:.1} MiB, peak {peak:.1} MiB \
         (sampled {sampled_peak:.1}, VmHWM {hwm:.1}), after {rss_after:.1} MiB; \
         idle CPU over {IDLE:?}: before {idle_before} ticks, after {idle_after} ticks"
    );
    println!("{report}");
    assert!(
        peak - rss_before < RSS_CAP_MIB && rss_after - rss_before < RSS_CAP_MIB,
        "RSS grew over {RSS_CAP_MIB} MiB: {report}"
    );
    let cap = (idle_before as f64 * CPU_FACTOR) as u64 + CPU_SLACK_TICKS;
    assert!(
        idle_after <= cap,
        "idle CPU after the flood {idle_after} ticks > {cap}: {report}"
    );
}
