//! ArduPilot-style boat LOITER (the baseline holdfast is compared against) on the truth model,
//! without sockets: arms, switches LOITER at home and prints how far the boat wanders.
//!
//! `cargo run -p holdfast-sitl --example loiter_trace -- [force_n] [from_deg] [seconds]`

use holdfast_sitl::vehicle::Vehicle;
use holdfast_sitl::SitlConfig;
use mavlink::dialects::ardupilotmega::*;
use mavlink::MavHeader;

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    let mut c = SitlConfig::for_tests();
    c.environment.force_n = a.first().copied().unwrap_or(10.0);
    c.environment.from_deg = a.get(1).copied().unwrap_or(90.0);
    c.environment.gust_std_n = c.environment.force_n * 0.2;
    let seconds = a.get(2).copied().unwrap_or(300.0);
    let mut v = Vehicle::new(&c);
    let mut out = Vec::new();
    v.add_peer(1, &mut out);
    let h = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    for (cmd, p1, p2) in [
        (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
        (MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 5.0),
    ] {
        let m = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            command: cmd,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        });
        v.handle(1, &h, &m, &mut out);
    }
    let (tn, te) = v.autopilot.loiter().target;
    println!(
        "force {} N from {} deg, target ({tn:.2}, {te:.2}) m",
        c.environment.force_n, c.environment.from_deg
    );
    println!("    t      north     east   dist   yaw_deg  thrust  azimuth_deg");
    let steps = (seconds / v.physics.dt()) as u64;
    let (mut sum, mut n, mut max) = (0.0, 0u64, 0.0f64);
    for k in 0..steps {
        out.clear();
        v.step(&mut out);
        let t = v.truth();
        let d = (t.north() - tn).hypot(t.east() - te);
        if t.t >= 60.0 {
            sum += d;
            n += 1;
            max = max.max(d);
        }
        if k % 1000 == 999 {
            println!(
                "{:6.0} {:9.2} {:8.2} {:6.2} {:8.1} {:7.3} {:9.1}",
                t.t,
                t.north(),
                t.east(),
                d,
                t.yaw().to_degrees(),
                t.thrust,
                t.azimuth.to_degrees()
            );
        }
    }
    println!(
        "after 60 s: mean distance {:.2} m, max {:.2} m",
        sum / n.max(1) as f64,
        max
    );
}
