//! One MAVLink connection to the autopilot: opened with `mavlink::connect_async` (tcpout,
//! tcpin, udpin, udpout, serial), MAVLink 1 and 2 accepted, MAVLink 2 sent. Frames are read by
//! the one reader loop of `holdfast_mav::frames` (its error triage: unparsable frames are
//! skipped, a closed transport ends the link).

use std::sync::Arc;
use std::time::Duration;

use holdfast_mav::frames::{self, ReadEnd};
use holdfast_mav::Address;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{AsyncConnection, AsyncMavConnection, MavHeader, MavlinkVersion};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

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
}

pub struct Link {
    conn: Arc<AsyncConnection<MavMessage>>,
    header: MavHeader,
    rx: mpsc::Receiver<(MavHeader, MavMessage)>,
    reader: JoinHandle<ReadEnd>,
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
        let reader = frames::spawn_reader(conn.clone(), tx);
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

    /// Send `msg` as `from` (the connection numbers the frames).
    pub async fn send_as(&self, from: Address, msg: &MavMessage) -> Result<(), LinkError> {
        let header = MavHeader {
            sequence: self.header.sequence,
            ..from.header(0)
        };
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
