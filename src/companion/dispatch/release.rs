//! Letting go: trim on holdfast's channels for `engage.release_neutral_s`, then 0.

use holdfast_mav::dialect::MavMessage;
use holdfast_mav::msg::RcOverride;
use holdfast_mav::Address;

use super::Companion;
use crate::companion::chain::ManualChain;
use crate::companion::time::WallTime;

impl Companion {
    /// Let go: trim on holdfast's channels at once and for `engage.release_neutral_s`, then
    /// 0 ([`Companion::finish_release`]), so that a boat without an RC receiver, which keeps
    /// the last override it got (`RC_Channel::update`), is left at neutral.
    pub(super) fn release(&mut self) {
        self.status.pwm = None;
        self.control.stop();
        self.rival.clear();
        self.report.flush();
        let Some(ap) = self.live.autopilot() else {
            return;
        };
        let m = self.neutral(ap);
        self.outbox.push(m);
        self.neutral_sent = self.now;
        let hold = self.clock.wall_duration(self.cfg.engage.release_neutral_s);
        self.neutral_until = Some(self.now + hold);
    }

    pub(super) fn neutral(&mut self, ap: Address) -> MavMessage {
        let (st, th) = self.chain().rc_trim();
        let rc = &self.cfg.rc;
        RcOverride::new(ap)
            .set(rc.steering_channel, st)
            .set(rc.throttle_channel, th)
            .build()
    }

    /// The autopilot's MANUAL chain as far as the audit has read it.
    pub(super) fn chain(&mut self) -> ManualChain {
        if self.chain.0 != self.audit.stamp() {
            let rc = &self.cfg.rc;
            let c = ManualChain::from_audit(&self.audit, rc.steering_channel, rc.throttle_channel);
            self.chain = (self.audit.stamp(), c);
        }
        self.chain.1
    }

    /// Whether a release is still holding neutral (the shell waits for it at shutdown).
    pub fn releasing(&self) -> bool {
        self.neutral_until.is_some()
    }

    /// Trim again every 0.1 s while releasing (a datagram may be lost), then 0, twice.
    pub(super) fn keep_releasing(&mut self, now: WallTime) {
        let (Some(until), Some(ap)) = (self.neutral_until, self.live.autopilot()) else {
            return;
        };
        if now >= until {
            self.finish_release();
        } else if now.since(self.neutral_sent) >= self.clock.wall_duration(0.1) {
            let m = self.neutral(ap);
            self.outbox.push(m);
            self.neutral_sent = now;
        }
    }

    /// End a release now: 0 on holdfast's channels (twice: over UDP a single lost datagram
    /// would leave trim in force for RC_OVERRIDE_TIME).
    pub fn finish_release(&mut self) {
        self.neutral_until = None;
        let Some(ap) = self.live.autopilot() else {
            return;
        };
        let rc = &self.cfg.rc;
        let m = RcOverride::new(ap)
            .release(rc.steering_channel)
            .release(rc.throttle_channel)
            .build();
        self.outbox.push(m.clone());
        self.outbox.push(m);
    }
}
