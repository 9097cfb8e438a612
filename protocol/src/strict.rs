//! The strict decoding of client messages: a client message is a MessagePack **map** with string
//! keys, a string `"type"` and the documented type for every field (`docs/protocol.md`,
//! section 3). serde's derived decoding is looser than the protocol: it takes a struct as an
//! array, a variant by its integer index (`{"type":3}` would be a ping) and an enum as a map.
//! This decoder refuses those; it takes `nil` for every optional field, ignores keys it does not
//! know (a later version may add some) and refuses a key given twice.

use std::fmt;

use serde::de::{self, Deserializer, IgnoredAny, MapAccess, Visitor};
use serde::Deserialize;

use crate::msg::{ClientMsg, Input, Role};

/// A MessagePack string, nothing else (no binary, no integer).
struct Str(String);

impl<'de> Deserialize<'de> for Str {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = Str;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a string")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Str, E> {
                Ok(Str(v.to_string()))
            }
        }
        d.deserialize_str(V)
    }
}

/// `"pilot"` or `"spectator"` as a string (not a map, not an index).
fn role(s: Str) -> Result<Role, String> {
    match s.0.as_str() {
        "pilot" => Ok(Role::Pilot),
        "spectator" => Ok(Role::Spectator),
        other => Err(format!(
            "`role` must be \"pilot\" or \"spectator\", not {other:?}"
        )),
    }
}

/// True for a CSS colour `#rrggbb` (six hex digits, either case), the one form a hello's
/// `color` may take.
pub fn valid_color(c: &str) -> bool {
    let b = c.as_bytes();
    b.len() == 7 && b[0] == b'#' && b[1..].iter().all(u8::is_ascii_hexdigit)
}

/// Every field any client message has, each with its wire type; `None`: absent.
#[derive(Default)]
struct Fields {
    kind: Option<Str>,
    version: Option<u16>,
    name: Option<Str>,
    room: Option<Str>,
    passcode: Option<Option<Str>>,
    role: Option<Str>,
    resume_token: Option<Option<Str>>,
    color: Option<Option<Str>>,
    seq: Option<u32>,
    hand_target: Option<Option<[f32; 3]>>,
    hand_velocity: Option<Option<[f32; 3]>>,
    reel_rate_m_s: Option<Option<f32>>,
    tug: Option<Option<f32>>,
    tick: Option<u64>,
    nonce: Option<u64>,
    eye: Option<[f32; 3]>,
    target: Option<[f32; 3]>,
    fov_deg: Option<f32>,
}

struct MsgVisitor;

impl<'de> Visitor<'de> for MsgVisitor {
    type Value = Fields;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a map with a string `type`")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Fields, A::Error> {
        fn put<'de, A: MapAccess<'de>, T: Deserialize<'de>>(
            map: &mut A,
            slot: &mut Option<T>,
            key: &str,
        ) -> Result<(), A::Error> {
            if slot.is_some() {
                return Err(de::Error::custom(format!("key `{key}` given twice")));
            }
            *slot = Some(
                map.next_value()
                    .map_err(|e| de::Error::custom(format!("key `{key}`: {e}")))?,
            );
            Ok(())
        }
        let mut f = Fields::default();
        while let Some(Str(key)) = map.next_key::<Str>()? {
            let m = &mut map;
            match key.as_str() {
                "type" => put(m, &mut f.kind, &key)?,
                "version" => put(m, &mut f.version, &key)?,
                "name" => put(m, &mut f.name, &key)?,
                "room" => put(m, &mut f.room, &key)?,
                "passcode" => put(m, &mut f.passcode, &key)?,
                "role" => put(m, &mut f.role, &key)?,
                "resume_token" => put(m, &mut f.resume_token, &key)?,
                "color" => put(m, &mut f.color, &key)?,
                "seq" => put(m, &mut f.seq, &key)?,
                "hand_target" => put(m, &mut f.hand_target, &key)?,
                "hand_velocity" => put(m, &mut f.hand_velocity, &key)?,
                "reel_rate_m_s" => put(m, &mut f.reel_rate_m_s, &key)?,
                "tug" => put(m, &mut f.tug, &key)?,
                "tick" => put(m, &mut f.tick, &key)?,
                "nonce" => put(m, &mut f.nonce, &key)?,
                "eye" => put(m, &mut f.eye, &key)?,
                "target" => put(m, &mut f.target, &key)?,
                "fov_deg" => put(m, &mut f.fov_deg, &key)?,
                _ => {
                    map.next_value::<IgnoredAny>()?;
                }
            }
        }
        Ok(f)
    }
}

fn need<T>(v: Option<T>, key: &str, kind: &str) -> Result<T, String> {
    v.ok_or_else(|| format!("`{kind}` without the key `{key}`"))
}

impl Fields {
    fn into_msg(self) -> Result<ClientMsg, String> {
        let kind = self.kind.ok_or("no key `type`")?.0;
        let k = kind.as_str();
        Ok(match k {
            "hello" => ClientMsg::Hello {
                version: need(self.version, "version", k)?,
                name: need(self.name, "name", k)?.0,
                room: need(self.room, "room", k)?.0,
                passcode: self.passcode.flatten().map(|s| s.0),
                role: role(need(self.role, "role", k)?)?,
                resume_token: self.resume_token.flatten().map(|s| s.0),
                // A colour the server cannot use is no reason to refuse the pilot: it gets an
                // assigned one, as without the key.
                color: self.color.flatten().map(|s| s.0).filter(|c| valid_color(c)),
            },
            "input" => ClientMsg::Input(Input {
                seq: need(self.seq, "seq", k)?,
                hand_target: self.hand_target.flatten(),
                hand_velocity: self.hand_velocity.flatten(),
                reel_rate_m_s: self.reel_rate_m_s.flatten().unwrap_or(0.0),
                tug: self.tug.flatten().unwrap_or(0.0),
            }),
            "ack" => ClientMsg::Ack {
                tick: need(self.tick, "tick", k)?,
            },
            "ping" => ClientMsg::Ping {
                nonce: need(self.nonce, "nonce", k)?,
            },
            "view" => ClientMsg::View(crate::msg::View {
                eye: need(self.eye, "eye", k)?,
                target: need(self.target, "target", k)?,
                fov_deg: need(self.fov_deg, "fov_deg", k)?,
            }),
            other => return Err(format!("unknown message type {other:?}")),
        })
    }
}

impl<'de> Deserialize<'de> for ClientMsg {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_map(MsgVisitor)?
            .into_msg()
            .map_err(de::Error::custom)
    }
}

/// `nil` or a number, as an `f32` (nil: 0): for the optional numbers of [`Input`].
pub(crate) fn nil_as_zero<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(0.0))
}

#[cfg(test)]
mod tests {
    use crate::codec::{decode_client, encode_client};
    use crate::msg::{ClientMsg, Input, Role};

    /// MessagePack of a JSON-like value, written by serde_json's model through rmp-serde.
    fn mp(v: serde_json::Value) -> Vec<u8> {
        rmp_serde::to_vec_named(&v).expect("encodes")
    }

    #[test]
    fn every_message_round_trips() {
        for m in [
            ClientMsg::Hello {
                version: 1,
                name: "ada".into(),
                room: "festival".into(),
                passcode: Some("x".into()),
                role: Role::Spectator,
                resume_token: None,
                color: Some("#12abEF".into()),
            },
            ClientMsg::Input(Input {
                seq: 3,
                hand_target: Some([1.0, 2.0, 3.0]),
                hand_velocity: None,
                reel_rate_m_s: -1.5,
                tug: 0.5,
            }),
            ClientMsg::Ack { tick: 1 << 40 },
            ClientMsg::Ping { nonce: 9 },
            ClientMsg::View(crate::msg::View {
                eye: [1.0, 2.0, 3.0],
                target: [0.0, 20.0, -4.5],
                fov_deg: 60.0,
            }),
        ] {
            assert_eq!(decode_client(&encode_client(&m)).expect("decodes"), m);
        }
    }

    #[test]
    fn what_the_protocol_forbids_is_refused() {
        use serde_json::json;
        let refused = [
            // A hello as an array (serde's derived decoding takes a struct as a sequence).
            rmp_serde::to_vec(&json!(["hello", 1, "ada", "festival", null, "pilot"])).unwrap(),
            // An integer type tag (a variant index: 3 would be a ping).
            mp(json!({"type": 3, "nonce": 9})),
            // A role given as a map (serde's externally tagged enum form).
            mp(
                json!({"type": "hello", "version": 1, "name": "a", "room": "festival",
                      "role": {"pilot": null}}),
            ),
            mp(
                json!({"type": "hello", "version": 1, "name": "a", "room": "festival",
                      "role": "captain"}),
            ),
            // Wrong field types.
            mp(
                json!({"type": "hello", "version": "1", "name": "a", "room": "festival",
                      "role": "pilot"}),
            ),
            mp(
                json!({"type": "hello", "version": 1, "name": 7, "room": "festival",
                      "role": "pilot"}),
            ),
            mp(json!({"type": "ack", "tick": -1})),
            mp(json!({"type": "ack", "tick": 1.5})),
            mp(json!({"type": "ping", "nonce": "9"})),
            mp(json!({"type": "input", "seq": 1, "reel_rate_m_s": "fast"})),
            mp(json!({"type": "input", "seq": 1, "hand_target": [1.0, 2.0]})),
            // Missing required keys, unknown types, no type.
            mp(json!({"type": "ack"})),
            mp(json!({"type": "input"})),
            mp(json!({"type": "view", "x": 1})),
            mp(
                json!({"type": "view", "eye": [1.0, 2.0], "target": [0.0, 0.0, 0.0], "fov_deg": 60.0}),
            ),
            mp(
                json!({"type": "view", "eye": [1.0, 2.0, 3.0], "target": [0.0, 0.0, 0.0], "fov_deg": "wide"}),
            ),
            mp(json!({"nonce": 9})),
            // Not a map at all.
            mp(json!("ping")),
            mp(json!(3)),
        ];
        for (i, bytes) in refused.iter().enumerate() {
            assert!(
                decode_client(bytes).is_err(),
                "case {i} decoded as {:?}",
                decode_client(bytes)
            );
        }
        // A key given twice.
        let mut twice = vec![0x83];
        for (k, v) in [("type", "ping"), ("nonce", ""), ("nonce", "")] {
            twice.push(0xa0 | k.len() as u8);
            twice.extend_from_slice(k.as_bytes());
            if v.is_empty() {
                twice.push(0x01);
            } else {
                twice.push(0xa0 | v.len() as u8);
                twice.extend_from_slice(v.as_bytes());
            }
        }
        assert!(decode_client(&twice).is_err());
    }

    #[test]
    fn nil_is_taken_wherever_a_field_is_optional_and_unknown_keys_are_ignored() {
        use serde_json::json;
        let input = decode_client(&mp(json!({"type": "input", "seq": 4, "hand_target": null,
            "hand_velocity": null, "reel_rate_m_s": null, "tug": null, "later": [1, 2]})))
        .expect("decodes");
        assert_eq!(
            input,
            ClientMsg::Input(Input {
                seq: 4,
                ..Input::default()
            })
        );
        // Integers where floats are expected (JavaScript writes 1.0 as 1).
        let input = decode_client(&mp(
            json!({"type": "input", "seq": 5, "hand_target": [1, 2, 3],
            "reel_rate_m_s": 1}),
        ))
        .expect("decodes");
        assert_eq!(
            input,
            ClientMsg::Input(Input {
                seq: 5,
                hand_target: Some([1.0, 2.0, 3.0]),
                reel_rate_m_s: 1.0,
                ..Input::default()
            })
        );
        let hello = decode_client(&mp(json!({"type": "hello", "version": 1, "name": "a",
            "room": "festival", "passcode": null, "role": "pilot"})))
        .expect("decodes");
        assert!(matches!(
            hello,
            ClientMsg::Hello {
                passcode: None,
                resume_token: None,
                ..
            }
        ));
        let hello = decode_client(&mp(json!({"type": "hello", "version": 1, "name": "a",
            "room": "festival", "role": "pilot", "resume_token": "00ff"})))
        .expect("decodes");
        assert!(matches!(hello, ClientMsg::Hello { resume_token: Some(t), .. } if t == "00ff"));
        // A token that is not a string is refused.
        assert!(
            decode_client(&mp(json!({"type": "hello", "version": 1, "name": "a",
            "room": "festival", "role": "pilot", "resume_token": 7})))
            .is_err()
        );
        let hello = decode_client(&mp(json!({"type": "hello", "version": 1, "name": "a",
            "room": "festival", "role": "spectator"})))
        .expect("decodes");
        assert!(matches!(
            hello,
            ClientMsg::Hello {
                role: Role::Spectator,
                ..
            }
        ));
    }

    #[test]
    fn hello_color_is_kept_only_as_rrggbb() {
        use serde_json::json;
        let color = |c: serde_json::Value| match decode_client(&mp(json!({"type": "hello",
            "version": 1, "name": "a", "room": "festival", "role": "pilot", "color": c})))
        .expect("a bad colour does not refuse the hello")
        {
            ClientMsg::Hello { color, .. } => color,
            other => panic!("not a hello: {other:?}"),
        };
        assert_eq!(color(json!("#3a86FF")).as_deref(), Some("#3a86FF"));
        for bad in ["3a86ff", "#3a86f", "#3a86ff0", "#3g86ff", "red", "#", ""] {
            assert_eq!(color(json!(bad)), None, "{bad:?} is not #rrggbb");
        }
        assert_eq!(color(json!(null)), None);
        // A colour of the wrong type is a malformed hello, as for every other key.
        assert!(
            decode_client(&mp(json!({"type": "hello", "version": 1, "name": "a",
            "room": "festival", "role": "pilot", "color": 7})))
            .is_err()
        );
    }
}
