//! MAVLink 2 signing in the SITL, in-process over UDP with raw frames: an unsigned
//! SETUP_SIGNING sets the key (GCS_MAVLINK::handle_setup_signing); from then on what the SITL
//! sends is signed, unsigned, badly signed and replayed commands are dropped and counted, an
//! unsigned RADIO_STATUS is still taken, a signed command is obeyed, SETUP_SIGNING is refused
//! while armed, and an all-zero SETUP_SIGNING (signed, disarmed) turns signing off.

mod common;

use std::net::SocketAddr;
use std::time::Duration;

use common::*;
use holdfast_mav::signing::{Check, Signer, SigningKey};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, RADIO_STATUS_DATA, SETUP_SIGNING_DATA,
};
use tokio::net::UdpSocket;

const KEY: [u8; 32] = [7; 32];

struct Peer {
    sock: UdpSocket,
    to: SocketAddr,
    seq: u8,
}

impl Peer {
    fn frame(&mut self, msg: &MavMessage) -> Vec<u8> {
        self.seq = self.seq.wrapping_add(1);
        frames::encode(Address::GCS.header(self.seq), msg).unwrap()
    }

    async fn send(&self, bytes: &[u8]) {
        self.sock.send_to(bytes, self.to).await.unwrap();
    }

    /// Every frame received within `wall`.
    async fn collect(&self, wall: Duration) -> Vec<frames::Frame> {
        let mut out = Vec::new();
        let mut buf = vec![0u8; 65536];
        let end = tokio::time::Instant::now() + wall;
        while let Ok(Ok(n)) = tokio::time::timeout_at(end, self.sock.recv(&mut buf)).await {
            out.extend(frames::decode_datagram(&buf[..n]));
        }
        out
    }

    async fn arm_acks(&self, wall: Duration) -> Vec<MavResult> {
        self.collect(wall)
            .await
            .into_iter()
            .filter_map(|f| match f.msg {
                Some(MavMessage::COMMAND_ACK(a))
                    if a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM =>
                {
                    Some(a.result)
                }
                _ => None,
            })
            .collect()
    }
}

#[tokio::test]
async fn setup_signing_then_only_signed_commands_are_obeyed() {
    let sitl = spawn(quiet_config(5.0)).await;
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut p = Peer {
        sock,
        to: sitl.udp_addr().unwrap(),
        seq: 0,
    };
    let hb = p.frame(&msg::gcs_heartbeat());
    p.send(&hb).await;
    let setup = MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        initial_timestamp: 0,
        target_system: 1,
        target_component: 1,
        secret_key: KEY,
    });
    let f = p.frame(&setup);
    p.send(&f).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(sitl.link_stats().signing, "signing on");

    // What the SITL sends is now signed with the key (after what was queued before).
    p.collect(Duration::from_millis(300)).await;
    let checker = Signer::new(SigningKey::from_bytes(KEY), 0, 0);
    let got = p.collect(Duration::from_millis(1500)).await;
    let signed: Vec<_> = got
        .iter()
        .filter(|f| f.sender() == Address::AUTOPILOT)
        .map(|f| checker.check(&f.raw))
        .collect();
    assert!(!signed.is_empty());
    assert!(signed.iter().all(|c| *c == Check::Signed), "{signed:?}");

    // Unsigned and wrong-key commands: dropped.
    let arm = msg::arm(Address::AUTOPILOT, true);
    let unsigned = p.frame(&arm);
    p.send(&unsigned).await;
    let intruder = Signer::new(SigningKey::from_bytes([8; 32]), 0, 0);
    let f = p.frame(&arm);
    p.send(&intruder.sign(&f)).await;
    assert!(p.arm_acks(Duration::from_millis(800)).await.is_empty());
    // RADIO_STATUS unsigned is taken (it counts nowhere).
    let f = p.frame(&MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default()));
    p.send(&f).await;

    // Signed: obeyed. The same bytes again: a replay, dropped.
    let gcs = Signer::new(SigningKey::from_bytes(KEY), 0, 0);
    let f = p.frame(&arm);
    let good = gcs.sign(&f);
    p.send(&good).await;
    assert_eq!(
        p.arm_acks(Duration::from_millis(800)).await,
        vec![MavResult::MAV_RESULT_ACCEPTED]
    );
    p.send(&good).await;
    assert!(p.arm_acks(Duration::from_millis(800)).await.is_empty());
    let r = sitl.link_stats().refused;
    assert_eq!(
        (r.unsigned, r.bad_signature, r.replayed),
        (1, 1, 1),
        "{r:?}"
    );

    // Armed: SETUP_SIGNING, even signed, is refused with ArduPilot's text and the key stays
    // (GCS_MAVLINK::handle_setup_signing checks `hal.util->get_soft_armed()` first).
    let off = MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        initial_timestamp: 0,
        target_system: 1,
        target_component: 1,
        secret_key: [0; 32],
    });
    let f = p.frame(&off);
    p.send(&gcs.sign(&f)).await;
    let texts: Vec<String> = p
        .collect(Duration::from_millis(500))
        .await
        .into_iter()
        .filter_map(|f| match f.msg {
            Some(MavMessage::STATUSTEXT(t)) => Some(msg::text(&t.text)),
            _ => None,
        })
        .collect();
    assert!(
        texts
            .iter()
            .any(|t| t == "ERROR: Won't setup signing when armed"),
        "{texts:?}"
    );
    assert!(sitl.link_stats().signing, "still on while armed");

    // Disarmed (signed), an all-zero key with timestamp 0, signed: signing off; unsigned
    // commands obeyed again.
    let f = p.frame(&msg::arm(Address::AUTOPILOT, false));
    p.send(&gcs.sign(&f)).await;
    assert_eq!(
        p.arm_acks(Duration::from_millis(800)).await,
        vec![MavResult::MAV_RESULT_ACCEPTED]
    );
    let f = p.frame(&off);
    p.send(&gcs.sign(&f)).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(!sitl.link_stats().signing, "signing off");
    let arm = p.frame(&msg::arm(Address::AUTOPILOT, true));
    p.send(&arm).await;
    assert_eq!(
        p.arm_acks(Duration::from_millis(800)).await,
        vec![MavResult::MAV_RESULT_ACCEPTED]
    );
    sitl.shutdown().await;
}
