//! One MAVLink connection to the autopilot: opened with `mavlink::connect_async`, MAVLink 1 and
//! 2 accepted, MAVLink 2 sent. A reader task forwards frames to a channel and ends on an I/O
//! error (a disconnect); frames that fail to parse are skipped.

use std::sync::Arc;
use std::time::Duration;

use holdfast_mav::Address;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{AsyncConnection, AsyncMavConnection, MavHeader, MavlinkVersion};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

/// A send that takes longer than this means the link is stuck.
const SEND_TIMEOUT: Duration = Duration::from_secs(2);

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot open {address}: {source}")]
    Open {
        address: String,
        source: std::io::Error,
    },
    #[error("send failed: {0}")]
    Send(String),
    #[error("send timed out")]
    SendTimeout,
}

pub struct Link {
    conn: Arc<AsyncConnection<MavMessage>>,
    header: MavHeader,
    rx: mpsc::Receiver<(MavHeader, MavMessage)>,
    reader: JoinHandle<()>,
}

impl Link {
    /// Open `address`, sending as `me`.
    pub async fn open(address: &str, me: Address) -> Result<Link, LinkError> {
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
        let reader_conn = conn.clone();
        let reader = tokio::spawn(async move {
            loop {
                match reader_conn.recv().await {
                    Ok(frame) => {
                        if tx.send(frame).await.is_err() {
                            return;
                        }
                    }
                    Err(MessageReadError::Parse(e)) => {
                        tracing::debug!("skipping a frame that does not parse: {e}");
                    }
                    Err(MessageReadError::Io(e))
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::Interrupted | std::io::ErrorKind::WouldBlock
                        ) =>
                    {
                        continue
                    }
                    Err(MessageReadError::Io(e)) => {
                        tracing::warn!("link read error: {e}");
                        return;
                    }
                }
            }
        });
        Ok(Link {
            conn,
            header: me.header(0),
            rx,
            reader,
        })
    }

    /// The next frame; `None` once the connection is gone.
    pub async fn recv(&mut self) -> Option<(MavHeader, MavMessage)> {
        self.rx.recv().await
    }

    pub async fn send(&self, msg: &MavMessage) -> Result<(), LinkError> {
        match tokio::time::timeout(SEND_TIMEOUT, self.conn.send(&self.header, msg)).await {
            Ok(Ok(_)) => Ok(()),
            Ok(Err(e)) => Err(LinkError::Send(e.to_string())),
            Err(_) => Err(LinkError::SendTimeout),
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.reader.abort();
    }
}
