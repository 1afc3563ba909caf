//! Rover's failsafes and a boat with no RC receiver, on the pure `Vehicle` (no sockets): each
//! failsafe's trigger, action (mode), STATUSTEXT, CRITICAL in HEARTBEAT and recovery.
//! Times are simulated seconds; the expected delays are ArduPilot's (RC_FS_TIMEOUT 1 s,
//! FS_TIMEOUT 1.5 s, FS_GCS_TIMEOUT 5 s, EKF3 dead reckoning 7 s after a GPS loss before its
//! position is bad, then ekf_check 10 iterations at 10 Hz).
//!
//! The throttle goes through ArduPilot's output chain (`holdfast_sitl::output`): an override
//! comes out as what RC3 (dead zone 30) and SERVO3 scaling make of it ([`Sim::servo3_for`]),
//! and every change of throttle, HOLD's zero too, is slewed at MOT_SLEWRATE.

use holdfast_mav::dialect::{MavMessage, MavState, HEARTBEAT_DATA};
use holdfast_mav::{msg, Address, RoverMode};
use holdfast_sitl::ekf::Ekf;
use holdfast_sitl::output::{pwm_from_angle, pwm_to_angle_dz_trim};
use holdfast_sitl::vehicle::{Outgoing, Vehicle};
use holdfast_sitl::SitlConfig;
use mavlink::MavHeader;

const GCS: Address = Address {
    system: 255,
    component: 190,
};
const PEER: u64 = 1;

struct Sim {
    v: Vehicle,
    texts: Vec<(f64, String)>,
    last_hb: Option<HEARTBEAT_DATA>,
    last_rc: Option<holdfast_mav::dialect::RC_CHANNELS_DATA>,
    /// Send throttle (ch3) at this PWM at 10 Hz while `Some`.
    driving: Option<u16>,
    /// Send a GCS HEARTBEAT at 1 Hz while true.
    gcs_heartbeat: bool,
    next_drive: f64,
    next_hb: f64,
}

impl Sim {
    fn new(f: impl FnOnce(&mut SitlConfig)) -> Sim {
        let mut c = SitlConfig::for_tests();
        f(&mut c);
        c.validate().unwrap();
        let mut v = Vehicle::new(&c);
        let mut out = Vec::new();
        v.add_peer(PEER, &mut out);
        let mut s = Sim {
            v,
            texts: vec![],
            last_hb: None,
            last_rc: None,
            driving: None,
            gcs_heartbeat: false,
            next_drive: 0.0,
            next_hb: 0.0,
        };
        s.collect(out);
        s
    }

    fn t(&self) -> f64 {
        self.v.physics.time()
    }

    fn collect(&mut self, out: Vec<Outgoing>) {
        let t = self.t();
        for o in out {
            match o.msg {
                MavMessage::STATUSTEXT(st) => self.texts.push((t, msg::text(&st.text))),
                MavMessage::HEARTBEAT(h) => self.last_hb = Some(h),
                MavMessage::RC_CHANNELS(r) => self.last_rc = Some(r),
                _ => {}
            }
        }
    }

    fn send_from(&mut self, from: Address, m: MavMessage) {
        let h = MavHeader {
            system_id: from.system.into(),
            component_id: from.component,
            sequence: 0,
        };
        let mut out = Vec::new();
        self.v.handle(PEER, &h, &m, &mut out);
        self.collect(out);
    }

    fn send(&mut self, m: MavMessage) {
        self.send_from(GCS, m);
    }

    fn target(&self) -> Address {
        self.v.address()
    }

    fn set(&mut self, name: &str, value: f32) {
        let m = msg::param_set(self.target(), name, value);
        self.send(m);
    }

    fn mode(&mut self, m: RoverMode) {
        let m = msg::set_mode(self.target(), m);
        self.send(m);
    }

    fn arm(&mut self) {
        let m = msg::arm(self.target(), true);
        self.send(m);
    }

    fn throttle(&mut self, pwm: u16) {
        let m = msg::RcOverride::new(self.target()).set(3, pwm).build();
        self.send(m);
    }

    fn step(&mut self) {
        let t = self.t();
        if let Some(pwm) = self.driving {
            if t + 1e-9 >= self.next_drive {
                self.next_drive = t + 0.1;
                self.throttle(pwm);
            }
        }
        if self.gcs_heartbeat && t + 1e-9 >= self.next_hb {
            self.next_hb = t + 1.0;
            self.send(msg::gcs_heartbeat());
        }
        let mut out = Vec::new();
        self.v.step(&mut out);
        self.collect(out);
    }

    fn run_until(&mut self, t_end: f64) {
        while self.t() < t_end - 1e-9 {
            self.step();
        }
    }

    /// Run until `text` appears (or `t_max`); its time.
    fn until_text(&mut self, text: &str, t_max: f64) -> Option<f64> {
        let n = self.texts.len();
        while self.t() < t_max {
            self.step();
            if let Some((t, _)) = self.texts[n..].iter().find(|(_, s)| s == text) {
                return Some(*t);
            }
        }
        None
    }

    fn texts_after(&self, t0: f64) -> Vec<&str> {
        self.texts
            .iter()
            .filter(|(t, _)| *t >= t0)
            .map(|(_, s)| s.as_str())
            .collect()
    }

    fn current_mode(&self) -> RoverMode {
        self.v.autopilot.mode()
    }

    /// system_status of the next HEARTBEAT (1 Hz).
    fn next_status(&mut self) -> MavState {
        self.last_hb = None;
        while self.last_hb.is_none() {
            self.step();
        }
        self.last_hb.take().unwrap().system_status
    }

    fn next_rc(&mut self) -> holdfast_mav::dialect::RC_CHANNELS_DATA {
        self.last_rc = None;
        while self.last_rc.is_none() {
            self.step();
        }
        self.last_rc.take().unwrap()
    }

    fn throttle_pwm(&self) -> f64 {
        self.v.truth().throttle_pwm
    }

    /// The throttle demand (-100..100) that a steady RC3 input of `pwm` settles at:
    /// `RC_Channel::pwm_to_angle_dz_trim` with RC3_MIN/TRIM/MAX/DZ (MANUAL's control_in).
    fn throttle_pct_for(&self, pwm: u16) -> f64 {
        let p = &self.v.autopilot.output.params;
        pwm_to_angle_dz_trim(pwm, p.rc3_min, p.rc3_trim, p.rc3_max, p.rc3_dz, 100) as f64
    }

    /// The servo output for a steady RC3 input of `pwm` once the slew has settled: RC3
    /// scaling, `AP_MotorsUGV::get_scaled_throttle` (MOT_THR_MIN, MOT_THST_EXPO), then
    /// `SRV_Channel::pwm_from_angle` with SERVO3_MIN/TRIM/MAX. With the defaults,
    /// 1700 -> (1700 - 1530) * 100 / (1900 - 1530) = 45 -> 1500 + 45 * 4 = 1680.
    fn servo3_for(&self, pwm: u16) -> f64 {
        let c = &self.v.autopilot.output;
        let p = &c.params;
        let thr = self
            .throttle_pct_for(pwm)
            .clamp(-p.mot_thr_max, p.mot_thr_max);
        let scaled = c.scaled_throttle(thr);
        pwm_from_angle(scaled, p.servo3_min, p.servo3_trim, p.servo3_max, 100.0) as f64
    }

    /// Seconds MOT_SLEWRATE takes to move the throttle by `pct` %.
    fn slew_time(&self, pct: f64) -> f64 {
        let rate = self.v.autopilot.output.params.mot_slewrate;
        if rate > 0.0 {
            pct.abs() / rate
        } else {
            0.0
        }
    }

    /// Step through the slew of a throttle that was at `from_pct` % and is now demanded 0
    /// (HOLD): it must only move towards trim, and be at trim once MOT_SLEWRATE allows it.
    fn slews_to_trim(&mut self, from_pct: f64) {
        let t_end = self.t() + self.slew_time(from_pct) + 0.02;
        let trim = self.v.autopilot.output.params.servo3_trim as f64;
        let mut prev = self.throttle_pwm();
        while self.t() < t_end {
            self.step();
            let now = self.throttle_pwm();
            assert!(
                (now - trim).abs() <= (prev - trim).abs() && (now - trim) * (prev - trim) >= 0.0,
                "t {:.2}: {prev} -> {now}, not towards trim",
                self.t()
            );
            prev = now;
        }
        assert_eq!(self.throttle_pwm(), trim, "at trim after the slew");
    }

    /// Step until the EKF's position goes bad (`Ekf::position_ok` false); its time.
    fn until_ekf_bad(&mut self, t_max: f64) -> f64 {
        while self.v.ekf().position_ok() {
            assert!(self.t() < t_max, "the EKF still has a position at {t_max}");
            self.step();
        }
        self.t()
    }

    /// Step until the EKF has a position again; its time.
    fn until_ekf_ok(&mut self, t_max: f64) -> f64 {
        while !self.v.ekf().position_ok() {
            assert!(self.t() < t_max, "the EKF has no position at {t_max}");
            self.step();
        }
        self.t()
    }
}

/// EKF3 keeps dead-reckoning for `posRetryTimeNoVel_ms` (7 s) after the last fused fix; the
/// last fix came at most one GPS period (5 Hz) before SIM_GPS_DISABLE, and the EKF sees the
/// timeout (strictly past 7 s) at the start of a 10 ms step, so up to two steps later.
fn ekf_bad_after_gps_loss(dt: f64) -> bool {
    dt > Ekf::POS_RETRY_TIME_S - 0.2 - 1e-6 && dt <= Ekf::POS_RETRY_TIME_S + 0.021
}

/// ekf_check at 10 Hz: the first bad iteration comes within 0.1 s of the EKF going bad, the
/// tenth (EKF_CHECK_ITERATIONS_MAX) 0.9 s after it; the same for 10 good ones.
fn ekf_check_delay(dt: f64) -> bool {
    near(dt, 0.95, 0.051)
}

fn near(t: f64, want: f64, tol: f64) -> bool {
    (t - want).abs() <= tol
}

/// Armed, MANUAL, nothing else.
fn armed_manual(f: impl FnOnce(&mut SitlConfig)) -> Sim {
    let mut s = Sim::new(f);
    s.run_until(1.0);
    s.arm();
    s.mode(RoverMode::Manual);
    s
}

#[test]
fn default_boat_with_centred_sticks_never_failsafes() {
    // FS_THR_ENABLE=1 (default) and FS_GCS_ENABLE=1 with a GCS heartbeat at 1 Hz, as the
    // lock-step harness sends it (255/190): neither fires.
    let mut s = armed_manual(|c| c.autopilot.fs_gcs_enable = 1);
    s.gcs_heartbeat = true;
    s.driving = Some(1700);
    s.run_until(20.0);
    // Armed and driven (a disarmed boat's outputs stay at trim): the quiet is not a boat
    // that never started.
    assert!(s.throttle_pwm() > 1500.0, "{}", s.throttle_pwm());
    s.driving = None;
    s.run_until(40.0);
    assert!(s.texts.is_empty(), "{:?}", s.texts);
    assert_eq!(s.current_mode(), RoverMode::Manual);
    assert_eq!(s.next_status(), MavState::MAV_STATE_ACTIVE);
    assert_eq!(
        s.throttle_pwm(),
        1500.0,
        "the override lapsed to the sticks"
    );
    let rc = s.next_rc();
    assert_eq!((rc.chancount, rc.chan3_raw), (8, 1500));
}

#[test]
fn radio_failsafe_no_pulses_holds_and_clears_without_restoring_the_mode() {
    let mut s = armed_manual(|_| {});
    s.run_until(5.0);
    s.set("SIM_RC_FAIL", 1.0);
    let t0 = s.t();
    let t = s
        .until_text("Radio Failsafe", 10.0)
        .expect("radio failsafe");
    // RC_FS_TIMEOUT (1 s) without valid input, then FS_TIMEOUT (1.5 s).
    assert!(near(t - t0, 2.5, 0.05), "{:.3}", t - t0);
    assert_eq!(s.current_mode(), RoverMode::Hold, "FS_ACTION 2");
    assert_eq!(s.next_status(), MavState::MAV_STATE_CRITICAL);
    s.set("SIM_RC_FAIL", 0.0);
    let t1 = s.t();
    let tc = s
        .until_text("Radio Failsafe Cleared", t1 + 1.0)
        .expect("cleared");
    assert!(tc - t1 < 0.05);
    assert_eq!(s.current_mode(), RoverMode::Hold, "no return to MANUAL");
    assert_eq!(s.next_status(), MavState::MAV_STATE_STANDBY);
}

#[test]
fn an_active_override_is_valid_rc_input() {
    // Rover::read_radio refreshes last_valid_rc_ms whenever RC_Channels::read_input returns
    // true, which a new GCS override makes it do: no radio failsafe while overriding.
    let mut s = armed_manual(|_| {});
    s.driving = Some(1700);
    s.set("SIM_RC_FAIL", 1.0);
    s.run_until(20.0);
    assert!(s.texts.is_empty(), "{:?}", s.texts);
    // The override drives the boat: the servo output for an input of 1700 through RC3 and
    // SERVO3 scaling (dead zone 30: 1680), not trim.
    assert_eq!(s.servo3_for(1700), 1680.0);
    assert_eq!(s.throttle_pwm(), s.servo3_for(1700));
    assert_eq!(s.current_mode(), RoverMode::Manual);
    // Stop overriding: the failsafe follows.
    s.driving = None;
    let t0 = s.t();
    let t = s
        .until_text("Radio Failsafe", 30.0)
        .expect("radio failsafe");
    assert!(near(t - t0, 2.5, 0.15), "{:.3}", t - t0);
    assert_eq!(s.current_mode(), RoverMode::Hold);
    // HOLD, overrides cleared: the throttle slews from 45 % to trim at MOT_SLEWRATE.
    let from = s.throttle_pct_for(1700);
    s.slews_to_trim(from);
}

#[test]
fn sim_rc_fail_neutral_is_throttle_950_and_trips_only_a_higher_fs_thr_value() {
    let mut s = Sim::new(|c| c.autopilot.sim_rc_fail = 2);
    let rc = s.next_rc();
    assert_eq!((rc.chan1_raw, rc.chan3_raw), (1500, 950));
    s.run_until(10.0);
    assert!(s.texts.is_empty(), "950 >= FS_THR_VALUE 910: {:?}", s.texts);
    s.set("FS_THR_VALUE", 1000.0);
    let t0 = s.t();
    let t = s.until_text("Radio Failsafe", 20.0).expect("low throttle");
    assert!(near(t - t0, 1.5, 0.05), "{:.3}", t - t0);
    assert_eq!(
        s.current_mode(),
        RoverMode::Hold,
        "disarmed, but Rover acts anyway"
    );
}

#[test]
fn failsafe_in_hold_needs_fs_options_bit_0() {
    let mut s = Sim::new(|c| c.autopilot.initial_mode = 4);
    s.arm();
    s.set("SIM_RC_FAIL", 1.0);
    s.run_until(10.0);
    assert!(s.texts.is_empty(), "{:?}", s.texts);
    assert_eq!(
        s.next_status(),
        MavState::MAV_STATE_STANDBY,
        "not triggered"
    );
    s.set("FS_OPTIONS", 1.0);
    s.until_text("Radio Failsafe", 12.0)
        .expect("active in HOLD");
    assert_eq!(s.next_status(), MavState::MAV_STATE_CRITICAL);
}

#[test]
fn gcs_failsafe_after_fs_gcs_timeout_then_cleared_by_a_heartbeat() {
    // FS_THR_ENABLE=0: see the next test for why the text would read "Radio" otherwise.
    let mut s = armed_manual(|c| {
        c.autopilot.fs_gcs_enable = 1;
        c.autopilot.fs_thr_enable = 0;
    });
    s.gcs_heartbeat = true;
    s.run_until(10.0);
    s.gcs_heartbeat = false;
    let last = s.next_hb - 1.0;
    let t = s.until_text("GCS Failsafe", 30.0).expect("gcs failsafe");
    // FS_GCS_TIMEOUT 5 s (checked at 10 Hz), then FS_TIMEOUT 1.5 s.
    assert!(near(t - last, 6.5, 0.15), "{:.3}", t - last);
    assert_eq!(s.current_mode(), RoverMode::Hold);
    assert_eq!(s.next_status(), MavState::MAV_STATE_CRITICAL);
    // A companion speaking as the GCS sysid with another compid counts too.
    s.send_from(
        Address {
            system: 255,
            component: 191,
        },
        msg::gcs_heartbeat(),
    );
    let t1 = s.t();
    let tc = s
        .until_text("GCS Failsafe Cleared", t1 + 1.0)
        .expect("cleared");
    assert!(tc - t1 <= 0.11);
    assert_eq!(s.current_mode(), RoverMode::Hold);
    assert_eq!(s.next_status(), MavState::MAV_STATE_STANDBY);
}

#[test]
fn gcs_failsafe_needs_the_gcs_seen_once_and_from_sysid_mygcs() {
    let mut s = armed_manual(|c| c.autopilot.fs_gcs_enable = 1);
    // Heartbeats from another sysid do not count; the GCS was never seen.
    for _ in 0..3 {
        s.send_from(
            Address {
                system: 1,
                component: 191,
            },
            msg::gcs_heartbeat(),
        );
        let t = s.t();
        s.run_until(t + 1.0);
    }
    s.run_until(30.0);
    assert!(s.texts.is_empty(), "{:?}", s.texts);
    // An RC override from the GCS refreshes it (and it keeps the failsafe off while sent).
    s.driving = Some(1600);
    s.run_until(40.0);
    assert!(s.texts.is_empty(), "{:?}", s.texts);
    s.driving = None;
    let t0 = s.t();
    // With FS_THR_ENABLE=1 (default) radio_failsafe_check calls failsafe_trigger("Radio",
    // false) every loop, before the 10 Hz gcs_failsafe_check: it is that call which finds
    // the GCS bit older than FS_TIMEOUT, so ArduPilot announces it as "Radio Failsafe".
    let t = s.until_text("Radio Failsafe", 60.0).expect("gcs failsafe");
    assert!(near(t - t0, 6.5, 0.15), "{:.3}", t - t0);
    assert_eq!(s.v.autopilot.failsafe.bits(), 2, "FAILSAFE_EVENT_GCS only");
    assert_eq!(s.current_mode(), RoverMode::Hold);
    s.driving = Some(1600);
    s.until_text("GCS Failsafe Cleared", t + 1.0)
        .expect("cleared by the GCS clearing its bit");
}

#[test]
fn ekf_failsafe_in_loiter_holds_and_clears() {
    let mut s = Sim::new(|_| {});
    s.run_until(1.0);
    s.arm();
    s.mode(RoverMode::Loiter);
    assert_eq!(s.current_mode(), RoverMode::Loiter);
    // After 30 s of boot, so that "EKF variance" is not held back (EKF_CHECK_WARNING_TIME
    // counts from boot in ekf_check.cpp).
    s.run_until(31.0);
    s.set("SIM_GPS_DISABLE", 1.0);
    let t0 = s.t();
    // SIM_GPS_DISABLE drops the fix at once, but the EKF dead-reckons for 7 s: LOITER goes
    // on, no failsafe yet.
    let t_bad = s.until_ekf_bad(t0 + 10.0);
    assert!(ekf_bad_after_gps_loss(t_bad - t0), "{:.3}", t_bad - t0);
    assert!(s.texts_after(t0).is_empty(), "{:?}", s.texts_after(t0));
    assert_eq!(s.current_mode(), RoverMode::Loiter);
    assert!(!s.v.autopilot.failsafe.ekf());
    // Then ekf_check's 10 bad iterations at 10 Hz.
    let t = s
        .until_text("EKF failsafe", t_bad + 2.0)
        .expect("ekf failsafe");
    assert!(ekf_check_delay(t - t_bad), "{:.3}", t - t_bad);
    assert_eq!(s.texts_after(t0), vec!["EKF variance", "EKF failsafe"]);
    assert_eq!(s.current_mode(), RoverMode::Hold, "FS_EKF_ACTION 1");
    assert_eq!(s.next_status(), MavState::MAV_STATE_CRITICAL);
    s.set("SIM_GPS_DISABLE", 0.0);
    let t1 = s.t();
    // The next fix (5 Hz) resets the EKF to it; then 10 good iterations clear the failsafe.
    let t_ok = s.until_ekf_ok(t1 + 1.0);
    assert!(t_ok - t1 <= 0.2 + 0.011, "{:.3}", t_ok - t1);
    let tc = s
        .until_text("EKF failsafe cleared", t_ok + 2.0)
        .expect("cleared");
    assert!(ekf_check_delay(tc - t_ok), "{:.3}", tc - t_ok);
    assert_eq!(s.current_mode(), RoverMode::Hold);
    assert_eq!(s.next_status(), MavState::MAV_STATE_STANDBY);
}

#[test]
fn ekf_failsafe_from_the_velocity_test_ratio_with_a_position() {
    // Rover::ekf_over_threshold reads the EKF's variances against FS_EKF_THRESH (0.8): the
    // velocity test ratio alone at the threshold counts twice, so GPS velocities that jump by
    // >= 1.2 m/s (0.8 x 5 sigma x EK3_VELNE_M_NSE 0.3) between fixes trip the EKF failsafe
    // while the EKF still has a position.
    let mut s = Sim::new(|_| {});
    s.run_until(1.0);
    s.arm();
    s.mode(RoverMode::Loiter);
    s.run_until(31.0);
    assert!(s.v.ekf().variances().velocity < 0.8);
    s.set("SIM_GPS_VNOISE", 3.0);
    let t0 = s.t();
    let t = s
        .until_text("EKF failsafe", t0 + 5.0)
        .expect("ekf failsafe");
    assert!(t - t0 >= 0.9, "10 iterations at least: {:.3}", t - t0);
    assert!(
        s.v.ekf().position_ok(),
        "the position is fine: the variances did it"
    );
    assert_eq!(s.texts_after(t0), vec!["EKF variance", "EKF failsafe"]);
    assert_eq!(s.current_mode(), RoverMode::Hold);
    // FS_EKF_THRESH 0 disables ekf_check (and clears the failsafe at its next iteration).
    s.set("FS_EKF_THRESH", 0.0);
    let t1 = s.t();
    s.until_text("EKF failsafe cleared", t1 + 0.2)
        .expect("cleared");
    s.set("FS_EKF_THRESH", 0.8);
    s.set("SIM_GPS_VNOISE", 0.0);
    s.run_until(s.t() + 1.0);
    assert!(!s.v.autopilot.failsafe.ekf());
}

#[test]
fn ekf_failsafe_in_manual_is_critical_without_action_and_disarmed_is_nothing() {
    let mut s = armed_manual(|_| {});
    s.set("SIM_GPS_DISABLE", 1.0);
    let t0 = s.t();
    // The EKF's position goes bad 7 s after the GPS loss...
    let t_bad = s.until_ekf_bad(t0 + 10.0);
    assert!(ekf_bad_after_gps_loss(t_bad - t0), "{:.3}", t_bad - t0);
    assert!(!s.v.autopilot.failsafe.ekf());
    // ...and ekf_check sets the failsafe on its tenth bad iteration, 0.9-1 s later.
    s.run_until(t_bad + 0.89);
    assert!(
        !s.v.autopilot.failsafe.ekf(),
        "before ekf_check's 10 iterations"
    );
    s.run_until(t_bad + 1.0);
    // failsafe_ekf_event: failsafe.ekf is set, but MANUAL does not require a position.
    assert!(s.v.autopilot.failsafe.ekf());
    // No "EKF variance" in the first 30 s of boot, no "EKF failsafe" outside position modes.
    assert!(s.texts.is_empty(), "{:?}", s.texts);
    assert_eq!(s.current_mode(), RoverMode::Manual);
    assert_eq!(s.next_status(), MavState::MAV_STATE_CRITICAL);
    // Disarming clears it (ekf_check returns early and calls failsafe_ekf_off_event).
    let m = msg::arm(s.target(), false);
    s.send(m);
    let t_disarm = s.t();
    s.until_text("EKF failsafe cleared", t_disarm + 0.2)
        .expect("cleared at the next ekf_check");
    assert_eq!(s.next_status(), MavState::MAV_STATE_ACTIVE);
}

#[test]
fn no_receiver_keeps_the_last_override_without_the_radio_failsafe() {
    let mut s = Sim::new(|c| {
        c.autopilot.rc_receiver = false;
        c.autopilot.fs_thr_enable = 0;
    });
    let rc = s.next_rc();
    assert_eq!((rc.chancount, rc.chan1_raw, rc.chan3_raw), (0, 0, 0));
    s.arm();
    s.mode(RoverMode::Manual);
    assert_eq!(s.throttle_pwm(), 1500.0);
    s.driving = Some(1800);
    s.run_until(5.0);
    s.driving = None;
    let t_last = s.t();
    // What the chain makes of the last override (RC3 dead zone, SERVO3 scaling: 1788), and
    // not trim: the override drives the boat.
    let last = s.servo3_for(1800);
    assert!(last > 1500.0, "{last}");
    assert_eq!(s.throttle_pwm(), last);
    // Far past RC_OVERRIDE_TIME (3 s): nothing updates the channel, the output stays.
    s.run_until(t_last + 15.0);
    assert_eq!(s.throttle_pwm(), last);
    // A 0 release hands the channel to a receiver that has nothing to give.
    let m = msg::RcOverride::new(s.target()).release(3).build();
    s.send(m);
    s.run_until(t_last + 20.0);
    assert_eq!(s.throttle_pwm(), last);
    let rc = s.next_rc();
    assert_eq!((rc.chancount, rc.chan3_raw), (0, 1800));
    assert!(s.texts.is_empty(), "{:?}", s.texts);
    assert_eq!(s.current_mode(), RoverMode::Manual);
}

#[test]
fn no_receiver_with_fs_thr_enable_the_radio_failsafe_stops_the_boat() {
    let mut s = Sim::new(|c| {
        c.autopilot.rc_receiver = false;
        c.autopilot.rc_override_time = 1.0;
    });
    // At boot the throttle channel has never had input (radio_in 0 < FS_THR_VALUE): radio
    // failsafe after FS_TIMEOUT, HOLD, disarmed or not (failsafe_trigger has no armed check).
    let t = s.until_text("Radio Failsafe", 5.0).expect("at boot");
    assert!(near(t, 1.5, 0.05), "{t:.3}");
    assert_eq!(s.current_mode(), RoverMode::Hold);
    // An override is valid input: cleared. Then arm and drive in MANUAL.
    s.driving = Some(1800);
    s.until_text("Radio Failsafe Cleared", 4.0)
        .expect("cleared");
    s.arm();
    s.mode(RoverMode::Manual);
    s.run_until(10.0);
    // The servo output for an input of 1800 through RC3 and SERVO3 scaling (1788).
    let last = s.servo3_for(1800);
    assert!(last > 1500.0, "{last}");
    assert_eq!(s.throttle_pwm(), last);
    s.driving = None;
    let t_last = s.next_drive - 0.1;
    // Past RC_OVERRIDE_TIME (1 s here) the last override is still in force...
    s.run_until(t_last + 2.0);
    assert_eq!(s.throttle_pwm(), last);
    // ...until RC_FS_TIMEOUT (1 s) + FS_TIMEOUT (1.5 s): HOLD, overrides cleared...
    let t = s
        .until_text("Radio Failsafe", t_last + 5.0)
        .expect("failsafe");
    assert!(near(t - t_last, 2.5, 0.05), "{:.3}", t - t_last);
    assert_eq!(s.current_mode(), RoverMode::Hold);
    // ...and the throttle slews from 72 % to trim at MOT_SLEWRATE: the boat stops pushing.
    let from = s.throttle_pct_for(1800);
    s.slews_to_trim(from);
    assert_eq!(s.current_mode(), RoverMode::Hold);
    assert_eq!(s.next_status(), MavState::MAV_STATE_CRITICAL);
}
