//! The async shell around [`Companion`]: it owns the link, the timers and the reconnects,
//! turns `tokio::time::Instant` into the companion's [`WallTime`], sends the outbox and
//! publishes the status. Everything it decides is in the sans-IO companion.

use std::future::Future;
use std::time::Duration;

use tokio::sync::{mpsc, oneshot, watch};
use tokio::time::Instant;
use tracing::{info, warn};

use super::config::CompanionConfig;
use super::dispatch::{Companion, CompanionStatus};
use super::guided::RunResult;
use super::link::{Link, LinkError};
use super::time::WallTime;

/// Wall-clock period of the housekeeping tick.
const TICK: Duration = Duration::from_millis(20);

struct Shell {
    c: Companion,
    epoch: Instant,
    status: Option<watch::Sender<CompanionStatus>>,
    /// Where a finished guided identification run goes (`holdfast identify --run`).
    identified: Option<mpsc::UnboundedSender<RunResult>>,
}

impl Shell {
    fn now(&self) -> WallTime {
        WallTime(self.epoch.elapsed().as_secs_f64())
    }

    fn publish(&mut self) {
        if let Some(r) = self.c.take_identify_result() {
            match &self.identified {
                Some(tx) if tx.send(r).is_ok() => {}
                _ => warn!("identify: a guided run ended but nobody takes its log"),
            }
        }
        if let Some(tx) = &self.status {
            tx.send_if_modified(|s| {
                if s != self.c.status() {
                    *s = self.c.status().clone();
                    true
                } else {
                    false
                }
            });
        }
    }

    /// Send the outbox; an error means the link is gone.
    async fn flush(&mut self, link: &Link) -> Result<(), LinkError> {
        self.publish();
        for (from, m) in self.c.take_outbox() {
            link.send_as(from, &m).await?;
        }
        Ok(())
    }

    /// Neutral for `engage.release_neutral_s` (at most 2 s of wall time), then 0.
    async fn release_at_shutdown(&mut self, link: &Link) -> Result<(), LinkError> {
        let give_up = Instant::now() + Duration::from_secs(2);
        self.flush(link).await?;
        while self.c.releasing() && Instant::now() < give_up {
            tokio::time::sleep(TICK).await;
            let now = self.now();
            self.c.on_tick(now);
            self.flush(link).await?;
        }
        if self.c.releasing() {
            self.c.finish_release();
        }
        self.flush(link).await
    }

    fn instant_of(&self, w: WallTime) -> Instant {
        self.epoch + Duration::from_secs_f64(w.secs().clamp(0.0, 1e9))
    }

    /// Wait `d` before reconnecting, unless `stop` resolves first: then shut down and say so.
    async fn stopped_within<F: Future<Output = ()> + Unpin>(
        &mut self,
        stop: &mut F,
        d: Duration,
    ) -> bool {
        tokio::select! {
            biased;
            _ = stop => {
                self.shutdown();
                true
            }
            _ = tokio::time::sleep(d) => false,
        }
    }

    fn shutdown(&mut self) {
        let now = self.now();
        self.c.shutdown(now);
        self.publish();
    }
}

/// Run the companion until `stop` resolves: connect, reconnect, and on stop let go (release,
/// HOLD) before returning. `status`, if given, receives every change of the status.
pub async fn run_until(
    cfg: CompanionConfig,
    stop: impl Future<Output = ()>,
    status: Option<watch::Sender<CompanionStatus>>,
) -> anyhow::Result<()> {
    run(Companion::new(cfg)?, stop, status, None).await
}

/// Run a built companion until `stop` resolves; the results of guided identification runs
/// go to `identified`.
pub async fn run(
    c: Companion,
    stop: impl Future<Output = ()>,
    status: Option<watch::Sender<CompanionStatus>>,
    identified: Option<mpsc::UnboundedSender<RunResult>>,
) -> anyhow::Result<()> {
    // An unusable signing key stops holdfast at start, not at every reconnect.
    if let Some(path) = &c.config().security.signing_key_file {
        use anyhow::Context as _;
        holdfast_mav::signing::SigningKey::load(path)
            .with_context(|| format!("security.signing_key_file {}", path.display()))?;
    }
    let mut s = Shell {
        c,
        epoch: Instant::now(),
        status,
        identified,
    };
    tokio::pin!(stop);
    let address = s.c.config().link.address.clone();
    let me = s.c.address();
    let security = s.c.config().security.clone();
    let reconnect = Duration::from_secs_f64(s.c.config().link.reconnect_s);
    let mut connected_once = false;
    let mut failures = 0u32;
    loop {
        let link = tokio::select! {
            biased;
            _ = &mut stop => {
                s.shutdown();
                return Ok(());
            }
            r = Link::open(&address, me, &security) => r,
        };
        let mut link = match link {
            Ok(l) => {
                info!("connected to {address}");
                if connected_once {
                    s.c.reconnected();
                }
                connected_once = true;
                failures = 0;
                l
            }
            Err(e) => {
                failures += 1;
                if failures == 1 || failures % 30 == 0 {
                    warn!("{:#} (attempt {failures}); retrying", anyhow::Error::new(e));
                }
                if s.stopped_within(&mut stop, reconnect).await {
                    return Ok(());
                }
                continue;
            }
        };
        // Announce ourselves at once: udpout peers learn our address from it.
        s.c.heartbeat();
        let mut heartbeat = tokio::time::interval(Duration::from_secs(1));
        heartbeat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut tick = tokio::time::interval(TICK);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            if let Err(e) = s.flush(&link).await {
                warn!("link: {:#}", anyhow::Error::new(e));
                break;
            }
            let deadline =
                s.c.stale_deadline()
                    .map(|w| s.instant_of(w))
                    .unwrap_or_else(|| Instant::now() + Duration::from_secs(3600));
            tokio::select! {
                biased;
                _ = &mut stop => {
                    s.shutdown();
                    if let Err(e) = s.release_at_shutdown(&link).await {
                        warn!(
                            "could not send the release at shutdown: {:#}",
                            anyhow::Error::new(e)
                        );
                    }
                    return Ok(());
                }
                m = link.recv() => match m {
                    Some((h, m)) => { let now = s.now(); s.c.on_message(now, &h, &m) }
                    None => {
                        warn!("link to {address} closed");
                        break;
                    }
                },
                _ = tokio::time::sleep_until(deadline) => { let now = s.now(); s.c.on_tick(now) }
                _ = tick.tick() => { let now = s.now(); s.c.on_tick(now) }
                _ = heartbeat.tick() => s.c.heartbeat(),
            }
        }
        let now = s.now();
        s.c.link_lost(now);
        s.c.take_outbox();
        s.publish();
        drop(link);
        if s.stopped_within(&mut stop, reconnect).await {
            return Ok(());
        }
    }
}

/// `holdfast check`: connect, read the autopilot parameters of the pre-flight audit (waiting
/// at most `timeout`), and return its lines; nothing is driven.
pub async fn check(
    cfg: CompanionConfig,
    timeout: Duration,
) -> anyhow::Result<Vec<super::audit::Line>> {
    use anyhow::Context as _;
    let address = cfg.link.address.clone();
    let security = cfg.security.clone();
    let mut s = Shell {
        c: Companion::new(cfg)?,
        epoch: Instant::now(),
        status: None,
        identified: None,
    };
    let deadline = Instant::now() + timeout;
    let mut link =
        tokio::time::timeout_at(deadline, Link::open(&address, s.c.address(), &security))
            .await
            .with_context(|| format!("no connection to {address} within {timeout:?}"))??;
    s.c.heartbeat();
    let mut tick = tokio::time::interval(TICK);
    while !s.c.audit().done() {
        s.flush(&link).await?;
        tokio::select! {
            m = link.recv() => match m {
                Some((h, m)) => { let now = s.now(); s.c.on_message(now, &h, &m) }
                None => anyhow::bail!("link to {address} closed"),
            },
            _ = tick.tick() => { let now = s.now(); s.c.on_tick(now) }
            _ = tokio::time::sleep_until(deadline) => {
                anyhow::bail!("no autopilot answered on {address} within {timeout:?}")
            }
        }
    }
    Ok(s.c.audit().lines())
}

/// A companion running on the current tokio runtime.
pub struct CompanionHandle {
    stop: Option<oneshot::Sender<()>>,
    status: watch::Receiver<CompanionStatus>,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
}

impl CompanionHandle {
    /// The latest status.
    pub fn status(&self) -> CompanionStatus {
        self.status.borrow().clone()
    }

    /// A receiver to wait on status changes.
    pub fn watch(&self) -> watch::Receiver<CompanionStatus> {
        self.status.clone()
    }

    /// Let go (release the overrides, put the boat in HOLD if holdfast was driving) and end.
    pub async fn stop(mut self) -> anyhow::Result<()> {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        (&mut self.task).await?
    }

    /// End without letting go, like a crash (the autopilot's RC_OVERRIDE_TIME takes over).
    pub fn abort(self) {
        self.task.abort();
    }

    pub fn is_finished(&self) -> bool {
        self.task.is_finished()
    }
}

/// Start the companion on the current tokio runtime. The companion is built here, so a bad
/// configuration (or flight log path) fails before anything runs.
pub fn spawn(cfg: CompanionConfig) -> anyhow::Result<CompanionHandle> {
    Ok(spawn_companion(Companion::new(cfg)?, None))
}

/// [`spawn`] a built companion (e.g. one told to [`Companion::identify_when_ready`]); the
/// logs of its guided identification runs come out of the returned receiver.
pub fn spawn_identifying(c: Companion) -> (CompanionHandle, mpsc::UnboundedReceiver<RunResult>) {
    let (tx, rx) = mpsc::unbounded_channel();
    (spawn_companion(c, Some(tx)), rx)
}

fn spawn_companion(
    c: Companion,
    identified: Option<mpsc::UnboundedSender<RunResult>>,
) -> CompanionHandle {
    let (stop_tx, stop_rx) = oneshot::channel::<()>();
    let (status_tx, status_rx) = watch::channel(CompanionStatus::default());
    let task = tokio::spawn(async move {
        run(
            c,
            async move {
                let _ = stop_rx.await;
            },
            Some(status_tx),
            identified,
        )
        .await
    });
    CompanionHandle {
        stop: Some(stop_tx),
        status: status_rx,
        task,
    }
}
