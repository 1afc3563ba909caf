//! MAVLink 2 signing on the companion's link (`[security]`): a raw UDP peer sends unsigned,
//! badly signed, replayed and good frames to a `Link` opened with `require_signed`; only the
//! good ones (and an unsigned RADIO_STATUS, as ArduPilot) come out, the others are counted,
//! and what the link sends is signed with the key.

use std::time::Duration;

use holdfast::companion::config::SecurityConfig;
use holdfast::companion::link::Link;
use holdfast_mav::signing::{Check, Signer, SigningKey};
use holdfast_mav::{frames, msg, Address};
use mavlink::dialects::ardupilotmega::{MavMessage, RADIO_STATUS_DATA};
use tokio::net::UdpSocket;

const KEY_HEX: &str = "00112233445566778899aabbccddeeff0123456789abcdeffedcba9876543210";

fn key_file(name: &str) -> std::path::PathBuf {
    holdfast_testkit::key_file(
        &holdfast_testkit::scratch_dir("link-signing"),
        name,
        KEY_HEX,
    )
}

fn hb(sys: u8, comp: u8) -> Vec<u8> {
    frames::encode(Address::new(sys, comp).header(0), &msg::gcs_heartbeat()).unwrap()
}

async fn next(link: &mut Link) -> Option<(mavlink::MavHeader, MavMessage)> {
    tokio::time::timeout(Duration::from_millis(500), link.recv())
        .await
        .ok()
        .flatten()
}

#[tokio::test]
async fn require_signed_admits_only_good_frames_and_signs_what_it_sends() {
    let port = {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        s.local_addr().unwrap().port()
    };
    let security = SecurityConfig {
        signing_key_file: Some(key_file("key")),
        link_id: 5,
        require_signed: true,
        commanders: vec![],
    };
    let me = Address::new(1, 191);
    let mut link = Link::open(&format!("udpin:127.0.0.1:{port}"), me, &security)
        .await
        .unwrap();
    let peer = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    peer.connect(("127.0.0.1", port)).await.unwrap();
    let gcs = Signer::new(SigningKey::from_hex(KEY_HEX).unwrap(), 9, 0);
    let mut wrong = *SigningKey::from_hex(KEY_HEX).unwrap().as_bytes();
    wrong[31] ^= 1;
    let intruder = Signer::new(SigningKey::from_bytes(wrong), 9, 0);

    // Unsigned, wrong key: ignored.
    peer.send(&hb(255, 190)).await.unwrap();
    peer.send(&intruder.sign(&hb(255, 190))).await.unwrap();
    // Good: taken.
    let good = gcs.sign(&hb(255, 190));
    peer.send(&good).await.unwrap();
    let (h, m) = next(&mut link).await.expect("the signed frame");
    assert_eq!((h.system_id, h.component_id), (255, 190));
    assert!(matches!(m, MavMessage::HEARTBEAT(_)));
    // Replayed: ignored. An unsigned RADIO_STATUS: taken, as ArduPilot does.
    peer.send(&good).await.unwrap();
    let radio = frames::encode(
        Address::new(51, 68).header(0),
        &MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default()),
    )
    .unwrap();
    peer.send(&radio).await.unwrap();
    let (_, m) = next(&mut link).await.expect("RADIO_STATUS");
    assert!(matches!(m, MavMessage::RADIO_STATUS(_)), "{m:?}");
    assert!(next(&mut link).await.is_none(), "nothing else");
    let c = link.refused();
    assert_eq!((c.unsigned, c.bad_signature, c.replayed), (1, 1, 1));

    // What the link sends is signed with the key and our link id.
    link.send_as(me, &msg::gcs_heartbeat()).await.unwrap();
    link.send_as(me, &msg::gcs_heartbeat()).await.unwrap();
    let mut buf = vec![0u8; 512];
    let checker = Signer::new(SigningKey::from_hex(KEY_HEX).unwrap(), 0, 0);
    for _ in 0..2 {
        let n = tokio::time::timeout(Duration::from_secs(2), peer.recv(&mut buf))
            .await
            .expect("a frame from the link")
            .unwrap();
        let f = &buf[..n];
        assert_eq!(checker.check(f), Check::Signed);
        let len = f[1] as usize;
        assert_eq!(f[10 + len + 2], 5, "link id");
        let d = frames::decode_datagram(f);
        assert_eq!(d[0].sender(), me);
    }
    // The timestamp is kept beside the key.
    let state = holdfast_mav::signing::state_file_for(security.signing_key_file.as_ref().unwrap());
    assert!(state.exists());
}

#[tokio::test]
async fn a_group_readable_key_file_is_refused_naming_it() {
    let p = key_file("loose");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o640)).unwrap();
        let security = SecurityConfig {
            signing_key_file: Some(p.clone()),
            ..Default::default()
        };
        let Err(e) = Link::open("udpin:127.0.0.1:0", Address::new(1, 191), &security).await else {
            panic!("opened with a loose key file");
        };
        let e = e.to_string();
        assert!(e.contains("loose") && e.contains("640"), "{e}");
        assert!(!e.contains(KEY_HEX), "{e}");
    }
}
