//! Messages as other languages' MessagePack libraries write them (bytes produced by Python's
//! msgpack): integers where Rust writes floats, float64 where Rust writes float32, missing
//! optional fields. The server must accept them.

use kitefest_protocol::codec::decode_client;
use kitefest_protocol::msg::{ClientMsg, Input, Role};

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

#[test]
fn hello_without_passcode_from_python_decodes() {
    let m = decode_client(&hex("85a474797065a568656c6c6fa776657273696f6e01a46e616d65a27079a4726f6f6da8666573746976616ca4726f6c65a570696c6f74")).unwrap();
    assert_eq!(
        m,
        ClientMsg::Hello {
            version: 1,
            name: "py".into(),
            room: "festival".into(),
            passcode: None,
            role: Role::Pilot,
            resume_token: None,
            color: None
        }
    );
}

#[test]
fn input_with_integer_and_float64_numbers_decodes() {
    let m = decode_client(&hex("85a474797065a5696e707574a373657103ab68616e645f7461726765749300cb3ff800000000000000ad7265656c5f726174655f6d5f73ffa374756700")).unwrap();
    assert_eq!(
        m,
        ClientMsg::Input(Input {
            seq: 3,
            hand_target: Some([0.0, 1.5, 0.0]),
            hand_velocity: None,
            reel_rate_m_s: -1.0,
            tug: 0.0
        })
    );
}

#[test]
fn ack_with_uint32_tick_decodes() {
    let m = decode_client(&hex("82a474797065a361636ba47469636bce00011170")).unwrap();
    assert_eq!(m, ClientMsg::Ack { tick: 70000 });
}
