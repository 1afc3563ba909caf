//! One frame read/write loop over any transport, after bluerobotics/mavlink-server's
//! `src/lib/drivers/generic_tasks.rs` (one receive task and one send task per link, with one
//! triage of errors), over rust-mavlink's frame decoder.
//!
//! Triage of receive errors ([`triage`]), the same for every transport:
//! - parse errors (bad CRC, unknown message id, a payload the dialect cannot parse): skip the
//!   frame and read on: a byte stream resynchronises on the next start byte;
//! - I/O errors of kind `Interrupted`, `WouldBlock` or `TimedOut`: transient, read on;
//! - every other I/O error (including `UnexpectedEof`, the peer closing a stream): the link
//!   is gone, the loop ends and returns it.
//!
//! Datagram transports (UDP) decode every frame of a datagram with [`decode_datagram`]; an ICMP
//! "port unreachable" (`ConnectionRefused`/`ConnectionReset` on the next receive or send)
//! concerns one earlier datagram, not the socket, so [`Datagrams`] and [`UdpSink`] read on.
//!
//! Frames go to an mpsc channel (bounded or unbounded, see [`Forward`]); the writer side takes
//! [`Packet`]s, each written not before its `at`, so latency can be injected.

use std::collections::VecDeque;
use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::sync::Arc;

use mavlink::dialects::ardupilotmega::{MavMessage, COMMAND_INT_DATA, COMMAND_LONG_DATA};
use mavlink::error::{MessageReadError, MessageWriteError};
use mavlink::{
    AsyncMavConnection, AsyncMavlinkReader, MAVLinkMessageRaw, MavHeader, MavlinkReader,
    MavlinkVersion, Message, MessageData,
};
use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};
use tokio::net::UdpSocket;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio::time::Instant;

use crate::addr::Address;

/// A decoded frame: its bytes (to forward unchanged), header and message, if the dialect could
/// parse it (a CRC-valid frame with, say, an unknown enum value is still a frame to route).
#[derive(Debug, Clone)]
pub struct Frame {
    pub raw: Arc<Vec<u8>>,
    pub header: MavHeader,
    pub version: MavlinkVersion,
    pub msg: Option<MavMessage>,
    /// The target fields (0/0 for broadcast or a message without targets).
    pub target: Address,
    /// A COMMAND_LONG / COMMAND_INT whose command id the dialect does not know: its id, so it
    /// can still be answered UNSUPPORTED as ArduPilot does.
    pub unknown_command: Option<u16>,
}

impl Frame {
    pub fn decode(raw: &MAVLinkMessageRaw) -> Frame {
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        let msg = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()).ok();
        let mut target = msg
            .as_ref()
            .map(|m| {
                Address::new(
                    m.target_system_id().unwrap_or(0),
                    m.target_component_id().unwrap_or(0),
                )
            })
            .unwrap_or_default();
        let mut unknown_command = None;
        let id = raw.message_id();
        if msg.is_none() && (id == COMMAND_LONG_DATA::ID || id == COMMAND_INT_DATA::ID) {
            // COMMAND_INT and COMMAND_LONG both carry command (u16) at 28 and the targets at
            // 30, 31; MAVLink 2 trims trailing zeros, so read past the end as zero.
            let p = raw.payload();
            let b = |i: usize| p.get(i).copied().unwrap_or(0);
            unknown_command = Some(u16::from_le_bytes([b(28), b(29)]));
            target = Address::new(b(30), b(31));
        }
        Frame {
            raw: Arc::new(match raw {
                MAVLinkMessageRaw::V1(m) => m.raw_bytes().to_vec(),
                MAVLinkMessageRaw::V2(m) => m.raw_bytes().to_vec(),
            }),
            header,
            version: raw.version(),
            msg,
            target,
            unknown_command,
        }
    }

    pub fn sender(&self) -> Address {
        Address::of_sender(&self.header)
    }

    /// Header and message, if the message parsed.
    pub fn into_message(self) -> Option<(MavHeader, MavMessage)> {
        let h = self.header;
        self.msg.map(|m| (h, m))
    }
}

/// What to do after a receive error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Triage {
    /// Skip it and read on.
    Skip,
    /// The link is gone.
    End,
}

/// The one triage of receive errors (see the module documentation).
pub fn triage(e: &MessageReadError) -> Triage {
    match e {
        MessageReadError::Parse(_) => Triage::Skip,
        MessageReadError::Io(e) => match e.kind() {
            io::ErrorKind::Interrupted | io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut => {
                Triage::Skip
            }
            _ => Triage::End,
        },
    }
}

/// Something frames come from.
pub trait FrameSource: Send {
    type Item: Send + 'static;
    fn recv(&mut self) -> impl Future<Output = Result<Self::Item, MessageReadError>> + Send;
}

/// A byte stream (TCP, serial, a pipe): MAVLink 1 and 2 frames.
impl<R: AsyncRead + Unpin + Send> FrameSource for AsyncMavlinkReader<R> {
    type Item = Frame;
    async fn recv(&mut self) -> Result<Frame, MessageReadError> {
        self.read_any_raw_message::<MavMessage>()
            .await
            .map(|raw| Frame::decode(&raw))
    }
}

/// A rust-mavlink connection (`mavlink::connect_async`), shared with a sending task.
impl FrameSource for Arc<mavlink::AsyncConnection<MavMessage>> {
    type Item = (MavHeader, MavMessage);
    fn recv(&mut self) -> impl Future<Output = Result<Self::Item, MessageReadError>> + Send {
        AsyncMavConnection::recv(&**self)
    }
}

/// Every frame of one datagram; parse errors skip a frame, the end of the datagram ends.
pub fn decode_datagram(bytes: &[u8]) -> Vec<Frame> {
    let mut out = Vec::new();
    let mut reader = MavlinkReader::new(bytes);
    loop {
        match reader.read_any_raw_message::<MavMessage>() {
            Ok(raw) => out.push(Frame::decode(&raw)),
            Err(e) => match e {
                MessageReadError::Parse(_) => continue,
                MessageReadError::Io(_) => break,
            },
        }
    }
    out
}

/// A UDP socket as a frame source: each frame with the address it came from.
pub struct Datagrams {
    socket: Arc<UdpSocket>,
    buf: Vec<u8>,
    pending: VecDeque<(SocketAddr, Frame)>,
}

impl Datagrams {
    pub fn new(socket: Arc<UdpSocket>) -> Self {
        Datagrams {
            socket,
            buf: vec![0; 65_536],
            pending: VecDeque::new(),
        }
    }
}

impl FrameSource for Datagrams {
    type Item = (SocketAddr, Frame);
    async fn recv(&mut self) -> Result<(SocketAddr, Frame), MessageReadError> {
        loop {
            if let Some(x) = self.pending.pop_front() {
                return Ok(x);
            }
            match self.socket.recv_from(&mut self.buf).await {
                Ok((n, from)) => self.pending.extend(
                    decode_datagram(&self.buf[..n])
                        .into_iter()
                        .map(|f| (from, f)),
                ),
                Err(e) if udp_transient(&e) => continue,
                Err(e) => return Err(MessageReadError::Io(e)),
            }
        }
    }
}

fn udp_transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused | io::ErrorKind::ConnectionReset
    )
}

/// Where a reader loop puts frames: a bounded or an unbounded tokio channel.
pub trait Forward<T>: Send + Sync {
    /// False once the receiver is gone.
    fn forward(&self, item: T) -> impl Future<Output = bool> + Send;
}

impl<T: Send> Forward<T> for mpsc::Sender<T> {
    async fn forward(&self, item: T) -> bool {
        self.send(item).await.is_ok()
    }
}

impl<T: Send> Forward<T> for mpsc::UnboundedSender<T> {
    async fn forward(&self, item: T) -> bool {
        self.send(item).is_ok()
    }
}

/// Why a reader loop ended.
#[derive(Debug, thiserror::Error)]
pub enum ReadEnd {
    #[error("the receiver of the frames is gone")]
    ReceiverGone,
    #[error("link closed")]
    Closed(#[source] io::Error),
}

/// Read frames from `src` until the link is gone, applying [`triage`], and forward each as
/// `wrap(item)` to `tx`.
pub async fn read_loop<S, T, F>(mut src: S, tx: &impl Forward<T>, mut wrap: F) -> ReadEnd
where
    S: FrameSource,
    T: Send,
    F: FnMut(S::Item) -> T + Send,
{
    loop {
        match src.recv().await {
            Ok(item) => {
                if !tx.forward(wrap(item)).await {
                    return ReadEnd::ReceiverGone;
                }
            }
            Err(e) => match (triage(&e), e) {
                (Triage::Skip, e) => tracing::trace!(?e, "skipped"),
                (Triage::End, MessageReadError::Io(e)) => return ReadEnd::Closed(e),
                (Triage::End, e) => {
                    return ReadEnd::Closed(io::Error::other(format!("{e:?}")));
                }
            },
        }
    }
}

/// [`read_loop`] on a task of its own, forwarding items unchanged.
pub fn spawn_reader<S, C>(src: S, tx: C) -> JoinHandle<ReadEnd>
where
    S: FrameSource + 'static,
    C: Forward<S::Item> + 'static,
{
    tokio::spawn(async move { read_loop(src, &tx, |x| x).await })
}

/// Bytes to write not before `at`.
#[derive(Debug, Clone)]
pub struct Packet {
    pub bytes: Arc<Vec<u8>>,
    pub at: Instant,
}

impl Packet {
    /// Bytes to write at once.
    pub fn now(bytes: Vec<u8>) -> Packet {
        Packet {
            bytes: Arc::new(bytes),
            at: Instant::now(),
        }
    }
}

/// Something frames are written to.
pub trait FrameSink: Send {
    fn send(&mut self, bytes: &[u8]) -> impl Future<Output = io::Result<()>> + Send;
}

/// A byte stream (TCP write half, serial port).
pub struct StreamSink<W>(pub W);

impl<W: AsyncWrite + Unpin + Send> FrameSink for StreamSink<W> {
    async fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.0.write_all(bytes).await
    }
}

/// A UDP socket, sending to `to` (or to its connected peer when `None`). A refused datagram
/// is lost, as UDP loses datagrams; the socket stays usable.
pub struct UdpSink {
    pub socket: Arc<UdpSocket>,
    pub to: Option<SocketAddr>,
}

impl FrameSink for UdpSink {
    async fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        let r = match self.to {
            Some(a) => self.socket.send_to(bytes, a).await,
            None => self.socket.send(bytes).await,
        };
        match r {
            Ok(_) => Ok(()),
            Err(e) if udp_transient(&e) => Ok(()),
            Err(e) => Err(e),
        }
    }
}

/// Write every packet from `rx` to `sink`, each not before its `at`, until the channel closes
/// (`Ok`) or a write fails for good (`Err`; `Interrupted`/`WouldBlock` drop the packet only).
pub async fn write_loop<K: FrameSink>(
    mut sink: K,
    mut rx: mpsc::Receiver<Packet>,
) -> io::Result<()> {
    while let Some(p) = rx.recv().await {
        tokio::time::sleep_until(p.at).await;
        match sink.send(&p.bytes).await {
            Ok(()) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::Interrupted | io::ErrorKind::WouldBlock
                ) =>
            {
                tracing::debug!(%e, "packet dropped");
            }
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// One MAVLink 2 frame.
pub fn encode(header: MavHeader, msg: &MavMessage) -> Result<Vec<u8>, MessageWriteError> {
    encode_versioned(MavlinkVersion::V2, header, msg)
}

/// One frame of `version` (MAVLink 1 refuses messages with ids above 255).
pub fn encode_versioned(
    version: MavlinkVersion,
    header: MavHeader,
    msg: &MavMessage,
) -> Result<Vec<u8>, MessageWriteError> {
    let mut buf = Vec::with_capacity(64);
    mavlink::write_versioned_msg(&mut buf, version, header, msg)?;
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg;

    fn hb(version: MavlinkVersion, sys: u8) -> Vec<u8> {
        encode_versioned(
            version,
            Address::new(sys, 190).header(0),
            &msg::gcs_heartbeat(),
        )
        .unwrap()
    }

    #[tokio::test]
    async fn garbage_valid_and_mavlink1_frames_through_the_loop() {
        let mut bytes = vec![0x00, 0x12, 0x34, 0x55, 0xaa];
        bytes.extend(hb(MavlinkVersion::V2, 7));
        // A frame with a broken CRC is skipped.
        let mut bad = hb(MavlinkVersion::V2, 8);
        let n = bad.len();
        bad[n - 1] ^= 0xff;
        bytes.extend(bad);
        bytes.extend([0x00, 0x01, 0x02]);
        bytes.extend(hb(MavlinkVersion::V1, 9));
        let (mut w, r) = tokio::io::duplex(4096);
        w.write_all(&bytes).await.unwrap();
        drop(w); // EOF ends the loop.
        let (tx, mut rx) = mpsc::unbounded_channel();
        let end = spawn_reader(AsyncMavlinkReader::new(r), tx).await.unwrap();
        assert!(
            matches!(end, ReadEnd::Closed(ref e) if e.kind() == io::ErrorKind::UnexpectedEof),
            "{end:?}"
        );
        let mut got = Vec::new();
        while let Ok(f) = rx.try_recv() {
            got.push(f);
        }
        let senders: Vec<_> = got.iter().map(|f| (f.sender().system, f.version)).collect();
        assert_eq!(
            senders,
            vec![(7, MavlinkVersion::V2), (9, MavlinkVersion::V1)]
        );
        assert!(matches!(got[0].msg, Some(MavMessage::HEARTBEAT(_))));
        assert_eq!(got[1].raw.as_slice(), hb(MavlinkVersion::V1, 9).as_slice());
        // The same bytes as one datagram decode the same way.
        let d: Vec<_> = decode_datagram(&bytes)
            .iter()
            .map(|f| f.sender().system)
            .collect();
        assert_eq!(d, vec![7, 9]);
    }

    #[test]
    fn triage_rules() {
        use mavlink::error::ParserError;
        let io = |k| MessageReadError::Io(io::Error::from(k));
        assert_eq!(triage(&io(io::ErrorKind::Interrupted)), Triage::Skip);
        assert_eq!(triage(&io(io::ErrorKind::WouldBlock)), Triage::Skip);
        assert_eq!(triage(&io(io::ErrorKind::UnexpectedEof)), Triage::End);
        assert_eq!(triage(&io(io::ErrorKind::ConnectionReset)), Triage::End);
        let parse = MessageReadError::Parse(ParserError::UnknownMessage { id: 9999 });
        assert_eq!(triage(&parse), Triage::Skip);
    }

    #[tokio::test]
    async fn unknown_command_keeps_its_id_and_target() {
        let MavMessage::COMMAND_LONG(mut c) = msg::arm(Address::AUTOPILOT, true) else {
            panic!()
        };
        c.target_component = 191;
        let mut b = encode(Address::GCS.header(0), &MavMessage::COMMAND_LONG(c)).unwrap();
        // Patch an unknown command id in (payload starts at 10 in MAVLink 2) and fix the CRC.
        let len = b[1] as usize;
        b[10 + 28..10 + 30].copy_from_slice(&54321u16.to_le_bytes());
        let crc = mavlink::calculate_crc(
            &b[1..10 + len],
            MavMessage::extra_crc(COMMAND_LONG_DATA::ID),
        );
        b[10 + len..12 + len].copy_from_slice(&crc.to_le_bytes());
        let f = decode_datagram(&b);
        assert_eq!(f.len(), 1);
        assert!(f[0].msg.is_none());
        assert_eq!(f[0].unknown_command, Some(54321));
        assert_eq!(f[0].target, Address::new(1, 191));
    }

    #[tokio::test]
    async fn writer_writes_in_order_and_ends_when_the_channel_closes() {
        let (w, mut r) = tokio::io::duplex(4096);
        let (tx, rx) = mpsc::channel(8);
        let t = tokio::spawn(write_loop(StreamSink(w), rx));
        tx.send(Packet::now(vec![1, 2])).await.unwrap();
        tx.send(Packet::now(vec![3])).await.unwrap();
        drop(tx);
        t.await.unwrap().unwrap();
        let mut got = Vec::new();
        tokio::io::AsyncReadExt::read_to_end(&mut r, &mut got)
            .await
            .unwrap();
        assert_eq!(got, vec![1, 2, 3]);
    }
}
