//! A client written only from `docs/protocol.md` in another language (Python with the `msgpack`
//! package and a standard-library WebSocket) joins a server and decodes keyframes and deltas.
//!
//! Runs it in a virtual environment under the target directory that the first test makes with
//! the packages of `tests/python/requirements.txt` (`msgpack`), so the machine needs `python3`
//! (with its `venv` module, or `pip`) and pip the Python package index, once.

mod python_env;
mod spawned_server;

use std::process::Command;

fn python(args: &[&str]) -> std::process::Output {
    Command::new(python_env::python())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/python/client.py"
        ))
        .args(args)
        .output()
        .expect("run the test environment's python")
}

fn last_json_line(out: &std::process::Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "python client failed ({}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout
        .lines()
        .last()
        .expect("the client prints its findings");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"))
}

/// The documented example bytes decode to the documented values in Python.
#[test]
fn python_decodes_the_examples_of_the_protocol_document() {
    let v = last_json_line(&python(&["--self-test"]));
    assert_eq!(v["self_test"], "ok");
}

#[test]
fn python_client_joins_decodes_keyframes_and_deltas_and_reels_in() {
    let server = spawned_server::start();
    let url = server.ws_url.clone();
    let v = last_json_line(&python(&[&url, "--seconds", "4"]));
    assert_eq!(v["ok"], true);
    assert!(v["keyframes"].as_u64().unwrap() >= 1, "{v}");
    // 30 snapshots/s for 4 s is 120; most must be deltas against acknowledged baselines.
    assert!(v["deltas"].as_u64().unwrap() >= 60, "too few deltas: {v}");
    assert!(v["kites_in_last"].as_u64().unwrap() >= 1, "{v}");
    // The client reels in at 1 m/s: its own kite's line, as decoded, gets shorter.
    let first = v["line_length_first_m"].as_f64().unwrap();
    let last = v["line_length_last_m"].as_f64().unwrap();
    assert!(
        last < first - 1.0,
        "line did not shorten: {first} m -> {last} m"
    );
}

/// In an SPH room every snapshot carries `wind_speeds` (docs/protocol.md 6.6) beside the
/// payload: the Python client decodes the payloads as before (a client that ignores the key
/// is unaffected) and finds one speed per particle, spread by the sail.
#[test]
fn python_client_decodes_an_sph_room_whose_snapshots_carry_wind_speeds() {
    let server = spawned_server::start();
    let url = server.ws_url.clone();
    let v = last_json_line(&python(&[
        &url,
        "--room",
        "thesis-single",
        "--seconds",
        "3",
    ]));
    assert_eq!(v["ok"], true, "{v}");
    let snapshots = v["keyframes"].as_u64().unwrap() + v["deltas"].as_u64().unwrap();
    assert!(snapshots >= 10, "{v}");
    assert_eq!(
        v["snapshots_with_wind_speeds"].as_u64(),
        Some(snapshots),
        "{v}"
    );
    assert!(v["wind_speed_spread_m_s"].as_f64().unwrap() >= 0.5, "{v}");
}

/// The Python client drops its TCP connection and resumes with its token, as the document
/// says: the same kite, player and name; the watcher sees `reconnecting` then `flying`.
#[test]
fn python_client_resumes_a_dropped_session() {
    let server = spawned_server::start();
    let url = server.ws_url.clone();
    let v = last_json_line(&python(&[&url, "--resume"]));
    assert_eq!(v["resumed"], true, "{v}");
    assert_eq!(v["name"], "py");
    let (before, after) = (
        v["line_before_m"].as_f64().unwrap(),
        v["line_after_m"].as_f64().unwrap(),
    );
    // The line held (no input reels it) while the pilot was away: no new kite at launch length.
    assert!((after - before).abs() < 0.1, "line {before} m -> {after} m");
    assert!(v["flying_tick"].as_u64() >= v["reconnecting_tick"].as_u64());
}

/// Payloads of the Rust coder, through kites joining and leaving, tails, particles and sensors,
/// decode in Python to exactly the same words and, in metres, to the Rust dequantization.
#[test]
fn python_decodes_rust_payloads_exactly() {
    use kitefest_protocol::delta;
    use kitefest_protocol::quant::{KiteState, QuantRanges, QuantState, WorldState};
    use serde_json::json;

    let mut seed = 0x2545_F491_4F6C_DD1Du64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let r = QuantRanges::default();
    let mut ids: Vec<u32> = vec![1, 2, 3];
    let mut cases = Vec::new();
    let mut states: Vec<QuantState> = Vec::new();
    for step in 0..40 {
        if rnd() < 0.3 {
            ids.remove((rnd() * ids.len() as f64) as usize % ids.len());
        }
        if rnd() < 0.3 || ids.is_empty() {
            ids.push(10 + step);
        }
        let mut w = WorldState::default();
        for &id in &ids {
            let t = step as f32 * 0.1 + id as f32;
            let pos = [30.0 * t.sin(), 20.0 + 5.0 * t.cos(), id as f32 * 8.0 - 20.0];
            let hand = [-20.0, 1.0, id as f32 * 8.0 - 20.0];
            let q = [0.3 * t.sin(), 0.2, 0.1 * t.cos(), 0.9];
            let n = q.iter().map(|c| c * c).sum::<f32>().sqrt();
            w.kites.push(KiteState {
                id,
                position: pos,
                orientation: q.map(|c| c / n),
                line_length_m: 30.0 + t,
                tension_hand_n: 20.0 + 10.0 * rnd() as f32,
                hand,
                line: (0..=12)
                    .map(|i| {
                        let s = i as f32 / 12.0;
                        [0, 1, 2].map(|a| {
                            hand[a] + (pos[a] - hand[a]) * s
                                - if a == 1 { 2.0 * s * (1.0 - s) } else { 0.0 }
                        })
                    })
                    .collect(),
                tails: (0..(id % 3))
                    .map(|j| {
                        (0..5)
                            .map(|i| {
                                [
                                    pos[0] + 0.4 * i as f32,
                                    pos[1] - 0.5,
                                    pos[2] + j as f32 * 0.3 + 0.2 * rnd() as f32,
                                ]
                            })
                            .collect()
                    })
                    .collect(),
            });
        }
        if step % 5 == 0 {
            w.wind_particles = (0..30)
                .map(|_| [40.0 * rnd() as f32 - 20.0, 30.0 * rnd() as f32, 5.0])
                .collect();
            w.sensor_forces = (0..4)
                .map(|_| ([0.0, 20.0, rnd() as f32], [0.5, -0.5 * rnd() as f32, 0.0]))
                .collect();
        }
        let q = QuantState::quantize(&w, &r);
        // Keyframes now and then, else deltas against a baseline 1 to 5 cases back.
        let baseline = if step % 13 == 0 {
            None
        } else {
            Some(states.len() - 1 - (rnd() * 5.0) as usize % states.len().min(5))
        };
        let payload = delta::encode(&q, baseline.map(|b| &states[b]));
        let metres = q.dequantize(&r);
        let kites: serde_json::Map<String, serde_json::Value> = q
            .kites
            .iter()
            .zip(&metres.kites)
            .map(|(k, m)| {
                (
                    k.id.to_string(),
                    json!({
                        "tails": k.tails, "words": k.words, "position": m.position,
                        "orientation": m.orientation, "line": m.line, "tails_m": m.tails,
                    }),
                )
            })
            .collect();
        let hex: String = payload.iter().map(|b| format!("{b:02x}")).collect();
        cases.push(json!({
            "payload": hex, "baseline": baseline, "kites": kites,
            "particles": q.wind_particles, "sensors": q.sensor_forces,
        }));
        states.push(q);
    }
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("protocol-vectors.json");
    std::fs::write(&path, json!({ "ranges": r, "cases": cases }).to_string())
        .expect("write vectors");
    let v = last_json_line(&python(&["--vectors", path.to_str().unwrap()]));
    assert_eq!(v["vectors"], "ok");
    assert_eq!(v["cases"], 40);
}
