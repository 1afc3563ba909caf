//! Lock-step, virtual-time simulation of the whole system: the SITL's vehicle, the companion
//! and a scripted operator in one process on one simulated clock ([`harness`]), scenarios
//! run to a truth log ([`scenario`]) and the statistics judged on it ([`metrics`]); the
//! guided identification run judged against its truth hull ([`identify`]).
//! Deterministic for a seed: the same scenario gives the same truth, bit for bit.

pub mod drive;
pub mod harness;
pub mod hulls;
pub mod identify;
pub mod metrics;
pub mod scenario;
pub mod wind;

pub use harness::{Harness, LinkFaults, Tamper};
pub use metrics::{hold_metrics, HoldMetrics};
pub use scenario::{Op, Outcome, Scenario, Session};
pub use wind::{WindCase, WindResult};
