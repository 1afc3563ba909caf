//! One MAVLink connection to the autopilot: opened with `mavlink::connect_async` (tcpout,
//! tcpin, udpin, udpout, serial), MAVLink 1 and 2 accepted, MAVLink 2 sent. Frames are read by
//! the one reader loop of `holdfast_mav::frames` (its error triage: unparsable frames are
//! skipped, a closed transport ends the link).
//!
//! MAVLink 2 signing (`[security]`, [`holdfast_mav::signing`]): with a key every frame sent
//! is signed (our own numbering and `send_raw`, since rust-mavlink's `setup_signing` keeps no
//! timestamp across restarts and counts nothing); with `require_signed` frames are read raw
//! and unsigned ones (but RADIO_STATUS / RADIO, as ArduPilot), badly signed and replayed ones
//! are ignored and counted, the counts logged at most every [`REFUSED_LOG_EVERY`].

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

use holdfast_mav::frames::{self, Frame, FrameSource, ReadEnd};
use holdfast_mav::signing::{self, Signer, SigningCounts, SigningError};
use holdfast_mav::Address;
use mavlink::consts::v2::IFLAG_SIGNED;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{AsyncConnection, AsyncMavConnection, MAVLinkMessageRaw, MavHeader, MavlinkVersion};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio::time::Instant;

use super::config::SecurityConfig;

/// Refused-frame counts are logged at most this often.
pub const REFUSED_LOG_EVERY: Duration = Duration::from_secs(10);

/// A send that takes longer than this means the link is stuck.
const SEND_TIMEOUT: Duration = Duration::from_secs(2);

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot open {address}")]
    Open {
        address: String,
        #[source]
        source: std::io::Error,
    },
    #[error("send failed")]
    Send(#[source] mavlink::error::MessageWriteError),
    #[error("send timed out")]
    SendTimeout,
    /// The key file could not be used (`security.signing_key_file`; the error names it).
    #[error("security.signing_key_file: {0}")]
    Signing(Arc<SigningError>),
}

/// One signer per (key file, link id) for the process, so the replay state, the timestamp
/// and the counts survive reconnections.
fn signer_for(security: &SecurityConfig) -> Result<Option<Arc<Signer>>, LinkError> {
    type Cache = Mutex<HashMap<(PathBuf, u8), Arc<Signer>>>;
    static SIGNERS: OnceLock<Cache> = OnceLock::new();
    let Some(path) = &security.signing_key_file else {
        return Ok(None);
    };
    let mut cache = SIGNERS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    let k = (path.clone(), security.link_id);
    if let Some(s) = cache.get(&k) {
        return Ok(Some(s.clone()));
    }
    let s = Arc::new(
        Signer::from_key_file(path, security.link_id)
            .map_err(|e| LinkError::Signing(Arc::new(e)))?,
    );
    tracing::info!(file = %path.display(), link_id = security.link_id, "MAVLink 2 signing on");
    cache.insert(k, s.clone());
    Ok(Some(s))
}

/// Frames read raw and admitted by the signer.
struct Admitted {
    conn: Arc<AsyncConnection<MavMessage>>,
    signer: Arc<Signer>,
    require: bool,
    logged: SigningCounts,
    logged_at: Option<Instant>,
}

impl Admitted {
    fn log_refused(&mut self) {
        let now = Instant::now();
        if self
            .logged_at
            .is_some_and(|t| now.duration_since(t) < REFUSED_LOG_EVERY)
        {
            return;
        }
        let c = self.signer.counts();
        if c != self.logged {
            tracing::warn!(
                unsigned = c.unsigned,
                bad_signature = c.bad_signature,
                replayed = c.replayed,
                "frames refused by signing (totals)"
            );
            self.logged = c;
            self.logged_at = Some(now);
        }
    }
}

impl FrameSource for Admitted {
    type Item = (MavHeader, MavMessage);
    async fn recv(&mut self) -> Result<Self::Item, MessageReadError> {
        loop {
            let raw = AsyncMavConnection::recv_raw(&*self.conn).await?;
            let bytes = match &raw {
                MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
                MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
            };
            let exempt = !self.require
                || signing::message_id(bytes).is_some_and(signing::ardupilot_accepts_unsigned);
            if !self.signer.admit(bytes, exempt) {
                self.log_refused();
                continue;
            }
            if let Some(m) = Frame::decode(&raw).into_message() {
                return Ok(m);
            }
        }
    }
}

/// Frames read raw without a key. A signed frame means its sender has signing on: an
/// ArduPilot with a key drops every unsigned frame (its `accept_unsigned_callback`), so
/// nothing holdfast sends is obeyed; said once in the log, since no STATUSTEXT of holdfast's
/// would reach the ground station.
struct Unkeyed {
    conn: Arc<AsyncConnection<MavMessage>>,
    warned: bool,
}

impl FrameSource for Unkeyed {
    type Item = (MavHeader, MavMessage);
    async fn recv(&mut self) -> Result<Self::Item, MessageReadError> {
        loop {
            let raw = AsyncMavConnection::recv_raw(&*self.conn).await?;
            if let MAVLinkMessageRaw::V2(m) = &raw {
                if !self.warned && m.incompatibility_flags() & IFLAG_SIGNED != 0 {
                    self.warned = true;
                    tracing::error!(
                        sysid = m.system_id(),
                        "the autopilot signs its frames (MAVLink 2 signing is on) and holdfast \
                         has no key ([security] signing_key_file): it will drop everything \
                         holdfast sends"
                    );
                }
            }
            if let Some(m) = Frame::decode(&raw).into_message() {
                return Ok(m);
            }
        }
    }
}

pub struct Link {
    conn: Arc<AsyncConnection<MavMessage>>,
    header: MavHeader,
    rx: mpsc::Receiver<(MavHeader, MavMessage)>,
    reader: JoinHandle<ReadEnd>,
    signer: Option<Arc<Signer>>,
    /// Sequence numbers of signed frames (sent raw, so not numbered by the connection).
    seq: AtomicU8,
}

impl Link {
    /// Open `address`, sending as `me`, with `security`'s signing.
    pub async fn open(
        address: &str,
        me: Address,
        security: &SecurityConfig,
    ) -> Result<Link, LinkError> {
        let signer = signer_for(security)?;
        let mut conn = mavlink::connect_async::<MavMessage>(address)
            .await
            .map_err(|source| LinkError::Open {
                address: address.to_string(),
                source,
            })?;
        conn.set_protocol_version(MavlinkVersion::V2);
        conn.set_allow_recv_any_version(true);
        let conn = Arc::new(conn);
        let (tx, rx) = mpsc::channel(1024);
        let reader = match &signer {
            None => frames::spawn_reader(
                Unkeyed {
                    conn: conn.clone(),
                    warned: false,
                },
                tx,
            ),
            Some(s) => frames::spawn_reader(
                Admitted {
                    conn: conn.clone(),
                    signer: s.clone(),
                    require: security.require_signed,
                    logged: SigningCounts::default(),
                    logged_at: None,
                },
                tx,
            ),
        };
        Ok(Link {
            conn,
            header: me.header(0),
            rx,
            reader,
            signer,
            seq: AtomicU8::new(0),
        })
    }

    /// Frames refused by signing so far (zero without `require_signed`).
    pub fn refused(&self) -> SigningCounts {
        self.signer.as_ref().map(|s| s.counts()).unwrap_or_default()
    }

    /// The next frame; `None` once the connection is gone.
    pub async fn recv(&mut self) -> Option<(MavHeader, MavMessage)> {
        self.rx.recv().await
    }

    /// Send `msg` as `from` (the connection numbers the frames).
    pub async fn send_as(&self, from: Address, msg: &MavMessage) -> Result<(), LinkError> {
        let header = MavHeader {
            sequence: self.header.sequence,
            ..from.header(0)
        };
        if let Some(s) = &self.signer {
            let header = from.header(self.seq.fetch_add(1, Ordering::Relaxed));
            let bytes = frames::encode(header, msg).map_err(LinkError::Send)?;
            let Some(raw) = s.sign_raw(&bytes, s.link_id()) else {
                return Err(LinkError::Send(mavlink::error::MessageWriteError::Io(
                    std::io::Error::other("cannot sign a MAVLink 1 frame"),
                )));
            };
            let raw = MAVLinkMessageRaw::V2(raw);
            return match tokio::time::timeout(SEND_TIMEOUT, self.conn.send_raw(&raw)).await {
                Ok(Ok(_)) => Ok(()),
                Ok(Err(e)) => Err(LinkError::Send(e)),
                Err(_) => Err(LinkError::SendTimeout),
            };
        }
        match tokio::time::timeout(SEND_TIMEOUT, self.conn.send(&header, msg)).await {
            Ok(Ok(_)) => Ok(()),
            Ok(Err(e)) => Err(LinkError::Send(e)),
            Err(_) => Err(LinkError::SendTimeout),
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.reader.abort();
    }
}
