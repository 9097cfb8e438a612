//! Every decoder meets random, truncated and corrupted bytes without panicking, and refuses
//! truncated payloads (a seeded loop; cheap enough for every test run).

mod common;

use common::{festival, Rng};
use kitefest_protocol::codec::{decode_client, decode_server, encode_client, encode_server};
use kitefest_protocol::delta;
use kitefest_protocol::msg::*;
use kitefest_protocol::quant::{QuantRanges, QuantState};

fn corpus() -> (Vec<Vec<u8>>, QuantState) {
    let r = QuantRanges::default();
    let a = QuantState::quantize(&festival(&[1, 2, 3], 0.0), &r);
    let b = QuantState::quantize(&festival(&[2, 3, 5], 0.2), &r);
    let payloads = vec![delta::encode(&a, None), delta::encode(&b, Some(&a))];
    let mut msgs = payloads.clone();
    msgs.push(encode_client(&ClientMsg::Hello {
        version: 1,
        name: "n".into(),
        room: "festival".into(),
        passcode: Some("p".into()),
        role: Role::Spectator,
        resume_token: None,
        color: None,
    }));
    msgs.push(encode_client(&ClientMsg::Input(Input {
        seq: 1,
        tug: 0.5,
        ..Default::default()
    })));
    msgs.push(encode_server(&ServerMsg::Snapshot(Snapshot {
        tick: 5,
        baseline: 3,
        keyframe: false,
        ack_input: 1,
        payload: payloads[1].clone(),
        wind_speeds: vec![],
    })));
    msgs.push(encode_server(&ServerMsg::Events {
        tick: 1,
        events: vec![Event::KiteReset {
            kite_id: 1,
            reason: "nan".into(),
        }],
    }));
    (msgs, a)
}

fn feed(bytes: &[u8], baseline: &QuantState) {
    let _ = delta::decode(bytes, Some(baseline));
    let _ = delta::decode(bytes, None);
    let _ = decode_client(bytes);
    let _ = decode_server(bytes);
}

#[test]
fn random_bytes_never_panic() {
    let (_, base) = corpus();
    let mut rng = Rng::new(11);
    for _ in 0..20_000 {
        let len = rng.below(200);
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.u64() as u8).collect();
        // Half of them start like a payload so the decoder gets past the header.
        if rng.below(2) == 0 && len >= 2 {
            bytes[0] = delta::PAYLOAD_VERSION;
            bytes[1] = rng.below(2) as u8;
        }
        feed(&bytes, &base);
    }
}

#[test]
fn truncated_and_corrupted_messages_never_panic() {
    let (msgs, base) = corpus();
    let mut rng = Rng::new(12);
    for m in &msgs {
        for cut in 0..m.len() {
            feed(&m[..cut], &base);
        }
        for _ in 0..3_000 {
            let mut c = m.clone();
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(c.len());
                c[i] ^= 1 << rng.below(8);
            }
            feed(&c, &base);
        }
    }
}

#[test]
fn a_truncated_payload_is_always_an_error() {
    let (msgs, base) = corpus();
    for p in &msgs[..2] {
        for cut in 0..p.len() {
            assert!(
                delta::decode(&p[..cut], Some(&base)).is_err(),
                "cut at {cut} accepted"
            );
        }
        let mut longer = p.clone();
        longer.push(0);
        assert!(matches!(
            delta::decode(&longer, Some(&base)),
            Err(delta::DeltaError::Trailing(1))
        ));
    }
}

#[test]
fn a_forged_huge_count_is_refused_without_allocating() {
    // version, keyframe, kite_count = 2^62
    let bytes = [1u8, 0, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x40];
    assert!(matches!(
        delta::decode(&bytes, None),
        Err(delta::DeltaError::BadCount { .. })
    ));
    let oversize = vec![0x90u8; kitefest_protocol::codec::MAX_CLIENT_MSG_BYTES + 1];
    assert!(matches!(
        decode_client(&oversize),
        Err(kitefest_protocol::codec::DecodeError::TooLarge(..))
    ));
}
