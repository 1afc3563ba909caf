//! MAVLink 2 message signing (<https://mavlink.io/en/guide/message_signing.html>), as
//! ArduPilot does it (libraries/GCS_MAVLink/GCS_Signing.cpp over the C library's
//! `mavlink_signature_check`), over rust-mavlink's `MAVLinkV2MessageRaw` signature helpers.
//!
//! - The key is 32 bytes, read from a file ([`SigningKey::load`]: 32 raw bytes or 64 hex
//!   digits; a file readable by group or others is refused on unix). The key is never logged
//!   (its `Debug` is redacted).
//! - The signature is the first 6 bytes of SHA-256(key + header + payload + CRC + link id +
//!   timestamp); the timestamp counts 10 µs since 2015-01-01 00:00 UTC and never goes back:
//!   each frame signed gets max(now, last + 1). With a state file ([`Signer::from_key_file`])
//!   the timestamp survives restarts: a reservation ahead of the last one used is written
//!   beside the key, and a restart starts at max(now, saved + 1).
//! - Replay protection per (link id, sysid, compid) stream: a timestamp not newer than the
//!   last one accepted from that stream is refused, and so is one more than a minute older
//!   than our own clock on first contact.
//! - Counters ([`SigningCounts`]) of refused frames: unsigned, bad signature, replayed.

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::SystemTime;

use mavlink::consts::v2::{IFLAG_SIGNED, SIGNATURE_SIZE, SIGNATURE_VALUE_SIZE};
use mavlink::consts::MAX_FRAME_SIZE;
use mavlink::dialects::ardupilotmega::{MavMessage, RADIO_STATUS_DATA};
use mavlink::{MAVLinkV2MessageRaw, Message, MessageData};

/// Key length in bytes.
pub const KEY_LEN: usize = 32;
/// Seconds from the Unix epoch to 2015-01-01 00:00 UTC.
pub const EPOCH_2015: u64 = 1_420_070_400;
/// One minute in signing-timestamp units (10 µs).
pub const ONE_MINUTE: u64 = 60 * 100_000;
/// Streams remembered for replay protection; a new one beyond this evicts the oldest.
pub const MAX_STREAMS: usize = 64;
/// How far ahead of the timestamp in use the state file's reservation is written (30 s).
const RESERVE: u64 = 30 * 100_000;

/// RADIO (ardupilotmega 166, deprecated in the dialect but still in ArduPilot's accept list).
const RADIO_ID: u32 = 166;
const STX_V2: u8 = 0xFD;
const HEADER_V2: usize = 10;

/// Why a key or its state could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SigningError {
    #[error("signing key file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("signing key file {path} has mode {mode:o}: it must not be readable by group or others (chmod 600)")]
    Mode { path: PathBuf, mode: u32 },
    #[error("signing key file {path}: expected 32 raw bytes or 64 hex digits, found {len} bytes")]
    Format { path: PathBuf, len: usize },
}

/// A 32-byte signing key. `Debug` shows no key material.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; KEY_LEN]);

impl fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SigningKey(<redacted>)")
    }
}

impl SigningKey {
    pub fn from_bytes(bytes: [u8; KEY_LEN]) -> Self {
        SigningKey(bytes)
    }

    pub fn as_bytes(&self) -> &[u8; KEY_LEN] {
        &self.0
    }

    /// All zeros: ArduPilot's "signing off" (with a zero timestamp).
    pub fn is_zero(&self) -> bool {
        self.0.iter().all(|b| *b == 0)
    }

    /// Parse 64 hex digits (surrounding whitespace ignored).
    pub fn from_hex(text: &str) -> Option<Self> {
        let t = text.trim();
        if t.len() != 2 * KEY_LEN || !t.is_ascii() {
            return None;
        }
        let mut k = [0u8; KEY_LEN];
        for (i, b) in k.iter_mut().enumerate() {
            *b = u8::from_str_radix(&t[2 * i..2 * i + 2], 16).ok()?;
        }
        Some(SigningKey(k))
    }

    /// Read a key file: 32 raw bytes, or 64 hex digits. On unix a file readable by group or
    /// others is refused, naming the file and its mode.
    pub fn load(path: &Path) -> Result<Self, SigningError> {
        let io = |source| SigningError::Io {
            path: path.to_path_buf(),
            source,
        };
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(path).map_err(io)?.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(SigningError::Mode {
                    path: path.to_path_buf(),
                    mode,
                });
            }
        }
        let bytes = std::fs::read(path).map_err(io)?;
        if bytes.len() == KEY_LEN {
            let mut k = [0u8; KEY_LEN];
            k.copy_from_slice(&bytes);
            return Ok(SigningKey(k));
        }
        std::str::from_utf8(&bytes)
            .ok()
            .and_then(SigningKey::from_hex)
            .ok_or(SigningError::Format {
                path: path.to_path_buf(),
                len: bytes.len(),
            })
    }
}

/// Now, in signing-timestamp units (10 µs since 2015-01-01).
pub fn now_timestamp() -> u64 {
    let us = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_micros())
        .unwrap_or(0);
    (us.saturating_sub(u128::from(EPOCH_2015) * 1_000_000) / 10) as u64
}

/// Message ids ArduPilot accepts unsigned once signing is on (`accept_unsigned_callback`):
/// RADIO_STATUS and RADIO, which telemetry radios inject.
pub fn ardupilot_accepts_unsigned(msgid: u32) -> bool {
    msgid == RADIO_STATUS_DATA::ID || msgid == RADIO_ID
}

/// What [`Signer::check`] found in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// Signed with our key, newer than anything seen from its stream.
    Signed,
    /// Not signed (or MAVLink 1).
    Unsigned,
    /// Signed, but not with our key (or altered).
    BadSignature,
    /// A valid signature with a timestamp not newer than its stream's last one, or more
    /// than a minute old on first contact.
    Replayed,
}

/// Counts of refused frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SigningCounts {
    pub unsigned: u64,
    pub bad_signature: u64,
    pub replayed: u64,
}

impl SigningCounts {
    pub fn total(&self) -> u64 {
        self.unsigned + self.bad_signature + self.replayed
    }
}

struct State {
    /// Our clock: the next timestamp to sign with is at least this + 1.
    timestamp: u64,
    /// Last accepted timestamp and an age counter per (link id, sysid, compid).
    streams: HashMap<(u8, u8, u8), (u64, u64)>,
    age: u64,
    /// The timestamp written to the state file (a reservation ahead of `timestamp`).
    reserved: u64,
}

/// Signs outgoing frames and checks incoming ones with one key. Shared between tasks.
pub struct Signer {
    key: SigningKey,
    link_id: u8,
    state: Mutex<State>,
    state_file: Option<PathBuf>,
    unsigned: AtomicU64,
    bad_signature: AtomicU64,
    replayed: AtomicU64,
}

impl fmt::Debug for Signer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Signer")
            .field("link_id", &self.link_id)
            .field("state_file", &self.state_file)
            .field("counts", &self.counts())
            .finish_non_exhaustive()
    }
}

/// The state file beside a key file: `<key file>.timestamp`.
pub fn state_file_for(key_file: &Path) -> PathBuf {
    let mut s = key_file.as_os_str().to_owned();
    s.push(".timestamp");
    PathBuf::from(s)
}

impl Signer {
    /// A signer without a state file, its timestamp starting at `start` (or now if later).
    pub fn new(key: SigningKey, link_id: u8, start: u64) -> Self {
        Signer {
            key,
            link_id,
            state: Mutex::new(State {
                timestamp: start.max(now_timestamp()),
                streams: HashMap::new(),
                age: 0,
                reserved: 0,
            }),
            state_file: None,
            unsigned: AtomicU64::new(0),
            bad_signature: AtomicU64::new(0),
            replayed: AtomicU64::new(0),
        }
    }

    /// Load the key from `key_file` ([`SigningKey::load`]) and the last timestamp from the
    /// state file beside it ([`state_file_for`]; absent = 0): the timestamp starts at
    /// max(now, saved + 1), and is kept there.
    pub fn from_key_file(key_file: &Path, link_id: u8) -> Result<Self, SigningError> {
        let key = SigningKey::load(key_file)?;
        let state_file = state_file_for(key_file);
        let saved = match std::fs::read_to_string(&state_file) {
            Ok(t) => t.trim().parse::<u64>().unwrap_or(0),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
            Err(source) => {
                return Err(SigningError::Io {
                    path: state_file,
                    source,
                })
            }
        };
        let mut s = Signer::new(key, link_id, saved.saturating_add(1));
        s.state_file = Some(state_file);
        // Reserve at once, so a crash right after start cannot reuse a timestamp.
        {
            let mut st = s.state.lock().expect("signing state");
            s.reserve(&mut st)?;
        }
        Ok(s)
    }

    pub fn link_id(&self) -> u8 {
        self.link_id
    }

    pub fn key(&self) -> &SigningKey {
        &self.key
    }

    /// The last timestamp used or seen.
    pub fn timestamp(&self) -> u64 {
        self.state.lock().expect("signing state").timestamp
    }

    /// Refused frames so far.
    pub fn counts(&self) -> SigningCounts {
        SigningCounts {
            unsigned: self.unsigned.load(Ordering::Relaxed),
            bad_signature: self.bad_signature.load(Ordering::Relaxed),
            replayed: self.replayed.load(Ordering::Relaxed),
        }
    }

    fn reserve(&self, st: &mut State) -> Result<(), SigningError> {
        let Some(path) = &self.state_file else {
            return Ok(());
        };
        if st.timestamp < st.reserved {
            return Ok(());
        }
        let r = st.timestamp + RESERVE;
        write_private(path, format!("{r}\n").as_bytes()).map_err(|source| SigningError::Io {
            path: path.clone(),
            source,
        })?;
        st.reserved = r;
        Ok(())
    }

    /// Sign one MAVLink 2 frame (signed or not: its signature is replaced) with our link id
    /// and the next timestamp. MAVLink 1 frames and anything that is not one whole frame
    /// come back unchanged.
    pub fn sign(&self, frame: &[u8]) -> Vec<u8> {
        self.sign_with(frame, self.link_id)
    }

    /// [`Signer::sign`] with another link id (one per link of a router).
    pub fn sign_with(&self, frame: &[u8], link_id: u8) -> Vec<u8> {
        match self.sign_raw(frame, link_id) {
            Some(m) => m.raw_bytes().to_vec(),
            None => frame.to_vec(),
        }
    }

    /// [`Signer::sign_with`] into rust-mavlink's raw frame type (`None` for MAVLink 1).
    pub fn sign_raw(&self, frame: &[u8], link_id: u8) -> Option<MAVLinkV2MessageRaw> {
        let mut m = v2_raw(frame)?;
        if m.incompatibility_flags() & IFLAG_SIGNED == 0 {
            // The CRC covers the incompatibility flags: set the flag, then recompute it.
            *m.incompatibility_flags_mut() |= IFLAG_SIGNED;
            let len = usize::from(m.payload_length());
            let extra = MavMessage::extra_crc(m.message_id());
            let mut buf = [0u8; MAX_FRAME_SIZE];
            buf[..m.raw_bytes().len()].copy_from_slice(m.raw_bytes());
            let crc = mavlink::calculate_crc(&buf[1..HEADER_V2 + len], extra);
            buf[HEADER_V2 + len..HEADER_V2 + len + 2].copy_from_slice(&crc.to_le_bytes());
            m = MAVLinkV2MessageRaw::from_bytes_unparsed(buf);
        }
        let ts = {
            let mut st = self.state.lock().expect("signing state");
            st.timestamp = (st.timestamp + 1).max(now_timestamp());
            if let Err(e) = self.reserve(&mut st) {
                tracing::warn!(%e, "signing timestamp not saved");
            }
            st.timestamp
        };
        *m.signature_link_id_mut() = link_id;
        m.signature_timestamp_bytes_mut()
            .copy_from_slice(&ts.to_le_bytes()[..6]);
        let mut sig = [0u8; SIGNATURE_VALUE_SIZE];
        m.calculate_signature(self.key.as_bytes(), &mut sig);
        m.signature_value_mut().copy_from_slice(&sig);
        Some(m)
    }

    /// Classify a received frame; a good signature advances its stream (and our clock, as
    /// the C library does). Counts nothing: see [`Signer::admit`].
    pub fn check(&self, frame: &[u8]) -> Check {
        let Some(m) = v2_raw(frame) else {
            return Check::Unsigned;
        };
        if m.incompatibility_flags() & IFLAG_SIGNED == 0 {
            return Check::Unsigned;
        }
        let mut sig = [0u8; SIGNATURE_VALUE_SIZE];
        m.calculate_signature(self.key.as_bytes(), &mut sig);
        if sig != m.signature_value() {
            return Check::BadSignature;
        }
        let ts = m.signature_timestamp();
        let Ok(sys) = u8::try_from(m.system_id()) else {
            return Check::BadSignature;
        };
        let stream = (m.signature_link_id(), sys, m.component_id());
        let mut st = self.state.lock().expect("signing state");
        st.timestamp = st.timestamp.max(now_timestamp());
        match st.streams.get(&stream) {
            Some((last, _)) if ts <= *last => return Check::Replayed,
            Some(_) => {}
            None if ts + ONE_MINUTE < st.timestamp => return Check::Replayed,
            None => {
                if st.streams.len() >= MAX_STREAMS {
                    if let Some(oldest) =
                        st.streams.iter().min_by_key(|(_, v)| v.1).map(|(k, _)| *k)
                    {
                        st.streams.remove(&oldest);
                    }
                }
            }
        }
        st.age += 1;
        let age = st.age;
        st.streams.insert(stream, (ts, age));
        st.timestamp = st.timestamp.max(ts);
        Check::Signed
    }

    /// Whether to take a received frame: signed frames that pass [`Signer::check`], and
    /// others only when `exempt` (e.g. [`ardupilot_accepts_unsigned`], or signing not
    /// required). Refused frames are counted.
    pub fn admit(&self, frame: &[u8], exempt: bool) -> bool {
        let c = self.check(frame);
        if c == Check::Signed || exempt {
            return true;
        }
        let counter = match c {
            Check::Unsigned => &self.unsigned,
            Check::BadSignature => &self.bad_signature,
            Check::Replayed => &self.replayed,
            Check::Signed => return true,
        };
        counter.fetch_add(1, Ordering::Relaxed);
        false
    }

    /// Write the timestamp in use to the state file (on shutdown; the reservation written
    /// while signing is already ahead of it).
    pub fn save(&self) -> Result<(), SigningError> {
        let Some(path) = &self.state_file else {
            return Ok(());
        };
        let mut st = self.state.lock().expect("signing state");
        let t = st.timestamp;
        write_private(path, format!("{t}\n").as_bytes()).map_err(|source| SigningError::Io {
            path: path.clone(),
            source,
        })?;
        st.reserved = t;
        Ok(())
    }
}

/// The message id of a frame's bytes (MAVLink 1 or 2), if it has a header.
pub fn message_id(frame: &[u8]) -> Option<u32> {
    match frame.first() {
        Some(&STX_V2) if frame.len() >= HEADER_V2 => {
            Some(u32::from_le_bytes([frame[7], frame[8], frame[9], 0]))
        }
        Some(0xFE) if frame.len() >= 6 => Some(u32::from(frame[5])),
        _ => None,
    }
}

/// One whole MAVLink 2 frame's bytes as rust-mavlink's raw type.
fn v2_raw(frame: &[u8]) -> Option<MAVLinkV2MessageRaw> {
    if frame.len() < HEADER_V2 + 2 || frame[0] != STX_V2 || frame.len() > MAX_FRAME_SIZE {
        return None;
    }
    let len = usize::from(frame[1]);
    let signed = frame[2] & IFLAG_SIGNED != 0;
    let need = HEADER_V2 + len + 2 + if signed { SIGNATURE_SIZE } else { 0 };
    if frame.len() < need {
        return None;
    }
    let mut buf = [0u8; MAX_FRAME_SIZE];
    buf[..need].copy_from_slice(&frame[..need]);
    Some(MAVLinkV2MessageRaw::from_bytes_unparsed(buf))
}

fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = {
        let mut s = path.as_os_str().to_owned();
        s.push(".tmp");
        PathBuf::from(s)
    };
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        o.mode(0o600);
    }
    std::io::Write::write_all(&mut o.open(&tmp)?, bytes)?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{frames, msg, Address};

    const KEY: [u8; 32] = [
        0x01, 0x23, 0x45, 0x67, 0x89, 0xab, 0xcd, 0xef, 0x10, 0x32, 0x54, 0x76, 0x98, 0xba, 0xdc,
        0xfe, 0x00, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88, 0x99, 0xaa, 0xbb, 0xcc, 0xdd,
        0xee, 0xff,
    ];

    fn hb(sys: u8) -> Vec<u8> {
        frames::encode(Address::new(sys, 190).header(3), &msg::gcs_heartbeat()).unwrap()
    }

    fn signer() -> Signer {
        Signer::new(SigningKey::from_bytes(KEY), 7, 0)
    }

    /// A fixed vector: the signature is SHA-256(key + frame bytes up to and including the
    /// link id and timestamp)[..6], computed independently here.
    #[test]
    fn signature_matches_the_spec() {
        let s = signer();
        let f = s.sign(&hb(255));
        let len = f[1] as usize;
        assert_eq!(f.len(), 10 + len + 2 + 13);
        assert_eq!(f[2] & IFLAG_SIGNED, IFLAG_SIGNED);
        assert_eq!(f[10 + len + 2], 7, "link id");
        let ts = u64::from_le_bytes({
            let mut b = [0u8; 8];
            b[..6].copy_from_slice(&f[10 + len + 3..10 + len + 9]);
            b
        });
        assert!(ts.abs_diff(now_timestamp()) < 100_000, "timestamp is now");
        // Recompute with an independent SHA-256 over the key and the frame bytes from the
        // magic byte to the timestamp (the MAVLink 2 signing spec).
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        h.update(KEY);
        h.update(&f[..f.len() - 6]);
        assert_eq!(&f[f.len() - 6..], &h.finalize()[..6]);
        // The CRC was recomputed with the flag set: the frame decodes.
        let d = frames::decode_datagram(&f);
        assert_eq!(d.len(), 1);
        assert!(matches!(d[0].msg, Some(MavMessage::HEARTBEAT(_))));
    }

    #[test]
    fn sign_then_verify_flip_and_replay() {
        let a = signer();
        let b = Signer::new(SigningKey::from_bytes(KEY), 3, 0);
        let f = a.sign(&hb(255));
        assert_eq!(b.check(&f), Check::Signed);
        // The same frame again is a replay.
        assert!(!b.admit(&f, false));
        assert_eq!(b.counts().replayed, 1);
        // A later frame is fine; timestamps only go up.
        let g = a.sign(&hb(255));
        assert!(b.admit(&g, false));
        // Flip one payload byte, or one signature byte.
        for i in [12, g.len() - 1] {
            let mut x = a.sign(&hb(255));
            x[i] ^= 0x01;
            assert_eq!(b.check(&x), Check::BadSignature, "byte {i}");
        }
        // Another key.
        let mut other = KEY;
        other[0] ^= 1;
        let c = Signer::new(SigningKey::from_bytes(other), 7, 0);
        assert!(!b.admit(&c.sign(&hb(255)), false));
        assert_eq!(b.counts().bad_signature, 1);
        // Unsigned: refused unless exempt.
        assert!(!b.admit(&hb(255), false));
        assert!(b.admit(&hb(255), true));
        assert_eq!(
            b.counts(),
            SigningCounts {
                unsigned: 1,
                bad_signature: 1,
                replayed: 1
            }
        );
    }

    #[test]
    fn a_stale_first_contact_is_refused() {
        let old = Signer::new(SigningKey::from_bytes(KEY), 1, 0);
        // Sign with a clock two minutes behind: patch the timestamp and re-sign by hand.
        let f = old.sign(&hb(255));
        let mut m = v2_raw(&f).unwrap();
        let ts = now_timestamp() - 2 * ONE_MINUTE;
        m.signature_timestamp_bytes_mut()
            .copy_from_slice(&ts.to_le_bytes()[..6]);
        let mut sig = [0u8; 6];
        m.calculate_signature(&KEY, &mut sig);
        m.signature_value_mut().copy_from_slice(&sig);
        let b = signer();
        assert_eq!(b.check(m.raw_bytes()), Check::Replayed);
        // Streams are per (link id, sysid, compid): a fresh one from another link is fine.
        assert_eq!(b.check(&signer().sign(&hb(255))), Check::Signed);
    }

    #[test]
    fn mavlink1_is_unsigned_and_unchanged() {
        let v1 = frames::encode_versioned(
            mavlink::MavlinkVersion::V1,
            Address::GCS.header(0),
            &msg::gcs_heartbeat(),
        )
        .unwrap();
        let s = signer();
        assert_eq!(s.sign(&v1), v1);
        assert_eq!(s.check(&v1), Check::Unsigned);
        assert_eq!(message_id(&v1), Some(0));
        assert_eq!(message_id(&hb(1)), Some(0));
        assert!(ardupilot_accepts_unsigned(109) && ardupilot_accepts_unsigned(166));
        assert!(!ardupilot_accepts_unsigned(76));
    }

    #[test]
    fn key_file_mode_format_and_timestamp_across_restarts() {
        let dir = std::env::temp_dir().join(format!("holdfast-signing-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("key");
        let hex: String = KEY.iter().map(|b| format!("{b:02x}")).collect();
        write_private(&path, format!("{hex}\n").as_bytes()).unwrap();
        assert_eq!(
            SigningKey::load(&path).unwrap(),
            SigningKey::from_bytes(KEY)
        );
        assert_eq!(
            format!("{:?}", SigningKey::from_bytes(KEY)),
            "SigningKey(<redacted>)"
        );
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
            let e = SigningKey::load(&path).unwrap_err().to_string();
            assert!(e.contains("key") && e.contains("644"), "{e}");
            assert!(!e.contains(&hex[..8]), "the key is not in the error");
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        }
        write_private(&dir.join("short"), b"abc").unwrap();
        assert!(matches!(
            SigningKey::load(&dir.join("short")),
            Err(SigningError::Format { len: 3, .. })
        ));
        // A saved timestamp far in the future: a restart continues after it.
        let future = now_timestamp() + 1_000 * ONE_MINUTE;
        write_private(&state_file_for(&path), format!("{future}").as_bytes()).unwrap();
        let s = Signer::from_key_file(&path, 2).unwrap();
        assert!(s.timestamp() > future);
        let f = s.sign(&hb(255));
        let t1 = v2_raw(&f).unwrap().signature_timestamp();
        s.save().unwrap();
        drop(s);
        let s2 = Signer::from_key_file(&path, 2).unwrap();
        let t2 = v2_raw(&s2.sign(&hb(255))).unwrap().signature_timestamp();
        assert!(t2 > t1, "{t2} > {t1}");
        // The reservation on disk is ahead of what was used.
        let saved: u64 = std::fs::read_to_string(state_file_for(&path))
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert!(saved > t2);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
