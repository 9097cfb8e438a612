//! Golden bytes pin the wire format: any change to a message's encoding or to the snapshot
//! payload coding fails here. A deliberate format change updates these bytes, `docs/protocol.md`
//! and `PROTOCOL_VERSION` together.

use kitefest_protocol::codec::{decode_client, decode_server, encode_client, encode_server};
use kitefest_protocol::delta;
use kitefest_protocol::msg::*;
use kitefest_protocol::quant::{KiteState, QuantRanges, QuantState, WorldState};

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn pin(actual: String, golden: &str, what: &str) {
    if golden.is_empty() {
        println!("GOLDEN {actual}");
    }
    assert_eq!(actual, golden, "{what}");
}

fn check_client(msg: ClientMsg, golden: &str) {
    let bytes = encode_client(&msg);
    pin(hex(&bytes), golden, &format!("encoding of {msg:?}"));
    assert_eq!(decode_client(&bytes).unwrap(), msg);
}

fn check_server(msg: ServerMsg, golden: &str) {
    let bytes = encode_server(&msg);
    pin(hex(&bytes), golden, &format!("encoding of {msg:?}"));
    assert_eq!(decode_server(&bytes).unwrap(), msg);
}

/// The kite of the examples in docs/protocol.md.
pub fn example_world(tick: u32) -> WorldState {
    let t = tick as f32;
    let position = [10.0 + 0.25 * t, 30.0, -2.0];
    let hand = [-20.0, 1.0, 0.0];
    let line: Vec<[f32; 3]> = (0..=10)
        .map(|i| {
            let s = i as f32 / 10.0;
            let sag = 4.0 * s * (1.0 - s);
            [
                hand[0] + (position[0] - hand[0]) * s,
                hand[1] + (position[1] - hand[1]) * s - sag,
                hand[2] + (position[2] - hand[2]) * s,
            ]
        })
        .collect();
    let tail = (0..4)
        .map(|i| [position[0] + 0.5 * i as f32, position[1] - 0.6, -2.0])
        .collect();
    let half = 0.3f32;
    WorldState {
        kites: vec![KiteState {
            id: 1,
            position,
            orientation: [0.0, half.sin(), 0.0, half.cos()],
            line_length_m: 42.5,
            tension_hand_n: 12.34,
            hand,
            line,
            tails: vec![tail],
        }],
        wind_particles: vec![],
        wind_speeds_m_s: vec![],
        sensor_forces: vec![],
    }
}

#[test]
fn hello() {
    check_client(
        ClientMsg::Hello {
            version: 1,
            name: "ada".into(),
            room: "festival".into(),
            passcode: None,
            role: Role::Pilot,
            resume_token: None,
            color: None,
        },
        "86a474797065a568656c6c6fa776657273696f6e01a46e616d65a3616461a4726f6f6da8666573746976616ca870617373636f6465c0a4726f6c65a570696c6f74",
    );
}

#[test]
fn input() {
    check_client(
        ClientMsg::Input(Input {
            seq: 7,
            hand_target: Some([0.0, 1.5, 0.25]),
            hand_velocity: None,
            reel_rate_m_s: -2.0,
            tug: 0.5,
        }),
        "86a474797065a5696e707574a373657107ab68616e645f74617267657493ca00000000ca3fc00000ca3e800000ad68616e645f76656c6f63697479c0ad7265656c5f726174655f6d5f73cac0000000a3747567ca3f000000",
    );
}

#[test]
fn ack_and_ping() {
    check_client(
        ClientMsg::Ack { tick: 300 },
        "82a474797065a361636ba47469636bcd012c",
    );
    check_client(
        ClientMsg::Ping { nonce: 42 },
        "82a474797065a470696e67a56e6f6e63652a",
    );
}

#[test]
fn welcome() {
    check_server(
        ServerMsg::Welcome(Welcome {
            version: 1,
            player_id: 3,
            kite_id: Some(1),
            tick_hz: 60.0,
            snapshot_hz: 30.0,
            room: RoomInfo {
                name: "festival".into(),
                description: "d".into(),
                kites: vec![KiteInfo {
                    id: 1,
                    name: "ada".into(),
                    color: "#ff0000".into(),
                    faces: vec![vec![[0.0, 0.5, 0.0], [0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]]],
                    tails: 1,
                    pilot: Some(3),
                }],
                wind_m_s: [5.0, 0.0, 0.0],
                sph_wind: false,
                ranges: QuantRanges::default(),
                rooms: vec!["festival".into()],
                room_list: vec![],
            },
            resume_token: Some("00112233445566778899aabbccddeeff".into()),
            resume_grace_s: 30.0,
            name: "ada".into(),
        }),
        "8aa474797065a777656c636f6d65a776657273696f6e01a9706c617965725f696403a76b6974655f696401a77469636b5f687aca42700000ab736e617073686f745f687aca41f00000a4726f6f6d87a46e616d65a8666573746976616cab6465736372697074696f6ea164a56b697465739186a2696401a46e616d65a3616461a5636f6c6f72a723666630303030a56661636573919393ca00000000ca3f000000ca0000000093ca3f000000ca00000000ca0000000093cabf000000ca00000000ca00000000a57461696c7301a570696c6f7403a877696e645f6d5f7393ca40a00000ca00000000ca00000000a87370685f77696e64c2a672616e6765738bac706f736974696f6e5f6d696e93cac3fa0000cac1200000cac3fa0000ac706f736974696f6e5f6d617893ca43fa0000ca43f50000ca43fa0000af706f736974696f6e5f737465705f6dca3c000000ac706f696e745f737465705f6dca3c800000b16f7269656e746174696f6e5f7363616c65ca45800000ad6c656e6774685f737465705f6dca3a83126fae74656e73696f6e5f737465705f6eca3dcccccdab6c696e655f706f696e747308ab7461696c5f706f696e747306af7061727469636c655f737465705f6dca3d000000ab666f7263655f7363616c65ca42fe0000a5726f6f6d7391a8666573746976616cac726573756d655f746f6b656ed9203030313132323333343435353636373738383939616162626363646465656666ae726573756d655f67726163655f73ca41f00000a46e616d65a3616461",
    );
}

#[test]
fn error_and_pong_and_events() {
    check_server(
        ServerMsg::Error { code: ErrorCode::WrongPasscode, message: "wrong passcode".into() },
        "83a474797065a56572726f72a4636f6465ae77726f6e675f70617373636f6465a76d657373616765ae77726f6e672070617373636f6465",
    );
    check_server(
        ServerMsg::Pong { nonce: 42 },
        "82a474797065a4706f6e67a56e6f6e63652a",
    );
    check_server(
        ServerMsg::Events {
            tick: 9,
            events: vec![Event::KiteRemoved { kite_id: 2 }, Event::Left { player_id: 4 }],
        },
        "83a474797065a66576656e7473a47469636b09a66576656e74739282a46b696e64ac6b6974655f72656d6f766564a76b6974655f69640282a46b696e64a46c656674a9706c617965725f696404",
    );
    check_server(
        ServerMsg::Events {
            tick: 9,
            events: vec![
                Event::PilotStatus { kite_id: 2, status: PilotStatus::Reconnecting },
                Event::PilotStatus { kite_id: 2, status: PilotStatus::Flying },
            ],
        },
        "83a474797065a66576656e7473a47469636b09a66576656e74739283a46b696e64ac70696c6f745f737461747573a76b6974655f696402a6737461747573ac7265636f6e6e656374696e6783a46b696e64ac70696c6f745f737461747573a76b6974655f696402a6737461747573a6666c79696e67",
    );
}

#[test]
fn snapshot_keyframe_and_delta() {
    let r = QuantRanges::default();
    let q0 = QuantState::quantize(&example_world(0), &r);
    let q1 = QuantState::quantize(&example_world(1), &r);
    let key = delta::encode(&q0, None);
    pin(hex(&key), "0100010100013380fc07805080e4070600f41200889805f60180c007801680e8070000002021013437033e41033e3f033233031e1d01004b002600002600002800002600002600000000", "keyframe payload");
    let d = delta::encode(&q1, Some(&q0));
    pin(hex(&d), "010101010101000000000000400000", "delta payload");
    check_server(
        ServerMsg::Snapshot(Snapshot {
            tick: 2,
            baseline: 2,
            keyframe: true,
            ack_input: 0,
            payload: key,
            wind_speeds: vec![],
        }),
        "86a474797065a8736e617073686f74a47469636b02a8626173656c696e6502a86b65796672616d65c3a961636b5f696e70757400a77061796c6f6164c44a0100010100013380fc07805080e4070600f41200889805f60180c007801680e8070000002021013437033e41033e3f033233031e1d01004b002600002600002800002600002600000000",
    );
    check_server(
        ServerMsg::Snapshot(Snapshot {
            tick: 4,
            baseline: 2,
            keyframe: false,
            ack_input: 7,
            payload: d,
            wind_speeds: vec![],
        }),
        "86a474797065a8736e617073686f74a47469636b04a8626173656c696e6502a86b65796672616d65c2a961636b5f696e70757407a77061796c6f6164c40f010101010101000000000000400000",
    );
}

/// The example of docs/protocol.md section 6.6: two wind particles and their speeds, which
/// travel as the snapshot's `wind_speeds` key beside the payload (payload bytes unchanged).
#[test]
fn snapshot_with_wind_speeds() {
    let r = QuantRanges::default();
    let w = WorldState {
        wind_particles: vec![[0.0, 2.0, 0.0], [0.5, 2.0, 0.0]],
        wind_speeds_m_s: vec![8.0, 9.53],
        ..WorldState::default()
    };
    let q = QuantState::quantize(&w, &r);
    assert_eq!(q.wind_speeds, [64, 76]);
    let payload = delta::encode(&q, None);
    check_server(
        ServerMsg::Snapshot(Snapshot {
            tick: 1,
            baseline: 1,
            keyframe: true,
            ack_input: 0,
            payload,
            wind_speeds: q.wind_speeds.clone(),
        }),
        "87a474797065a8736e617073686f74a47469636b01a8626173656c696e6501a86b65796672616d65c3a961636b5f696e70757400a77061796c6f6164c4100100000280fa01800680fa0120000000ab77696e645f737065656473c402404c",
    );
}
