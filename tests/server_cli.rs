//! `kitefest serve` as a user runs it: the first stdout line names the URL (port 0 works), a
//! port in use and a missing scene are clear errors.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

fn kitefest() -> Command {
    Command::new(env!("CARGO_BIN_EXE_kitefest"))
}

/// A scene directory with a one-kite festival.
fn scenes() -> std::path::PathBuf {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("serve-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let scene = "name = \"festival\"\n[[lines]]\nname = \"a\"\ntoward = [20.0, 20.0, 0.0]\nlength_m = 30.0\n\
                 [[kites]]\nname = \"k\"\nline = \"a\"\n";
    std::fs::write(dir.join("festival.toml"), scene).expect("scene");
    dir
}

/// Starts `kitefest serve` on a free loopback port; returns the child and the `HOST:PORT` that its
/// first stdout line names (`kitefest listening on http://HOST:PORT/`).
fn serve(scene_dir: &std::path::Path) -> (std::process::Child, String) {
    let mut child = kitefest()
        .args(["serve", "--addr", "127.0.0.1:0", "--scene-dir"])
        .arg(scene_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn kitefest serve");
    let mut first = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut first)
        .expect("first line");
    let addr = first
        .trim()
        .strip_prefix("kitefest listening on http://")
        .and_then(|a| a.strip_suffix('/'))
        .unwrap_or_else(|| panic!("first line: {first}"))
        .to_string();
    (child, addr)
}

#[test]
fn serve_prints_its_url_first_and_refuses_a_port_in_use() {
    let dir = scenes();
    let (mut child, addr) = serve(&dir);
    let addr = addr.as_str();
    let port: u16 = addr
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .expect("a port");
    assert!(addr.starts_with("127.0.0.1:") && port != 0, "{addr}");
    // The server answers on it.
    let mut tcp = std::net::TcpStream::connect(addr).expect("connect");
    tcp.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    use std::io::{Read, Write};
    write!(
        tcp,
        "GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
    )
    .expect("write");
    let mut reply = String::new();
    tcp.read_to_string(&mut reply).expect("read");
    assert!(
        reply.starts_with("HTTP/1.1 200") && reply.ends_with("ok\n"),
        "{reply}"
    );

    // A second server on the same port fails and names the flag.
    let out = kitefest()
        .args(["serve", "--addr", addr, "--scene-dir"])
        .arg(&dir)
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--addr") && err.contains(addr),
        "stderr: {err}"
    );
    // It fails before any room opens.
    assert!(!err.contains("room opened"), "stderr: {err}");
    // The OS error is said once.
    let os = err.matches("os error").count();
    assert_eq!(os, 1, "stderr: {err}");

    child.kill().expect("kill");
    let _ = child.wait();
}

#[test]
fn a_log_written_to_a_pipe_has_no_colour_codes() {
    let dir = scenes();
    let mut child = kitefest()
        .args(["serve", "--addr", "127.0.0.1:0", "--scene-dir"])
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn kitefest serve");
    let mut log = String::new();
    let mut reader = BufReader::new(child.stderr.take().expect("stderr"));
    while !log.contains("room opened") {
        let mut line = String::new();
        if reader.read_line(&mut line).expect("log line") == 0 {
            break;
        }
        log.push_str(&line);
    }
    child.kill().expect("kill");
    let _ = child.wait();
    assert!(log.contains("room opened"), "log: {log}");
    assert!(
        !log.contains('\u{1b}'),
        "ANSI codes in a piped log: {log:?}"
    );
}

#[test]
fn serve_without_a_festival_scene_says_which_file_is_missing() {
    let empty = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("serve-empty-{}", std::process::id()));
    std::fs::create_dir_all(&empty).expect("dir");
    let out = kitefest()
        .args(["serve", "--addr", "127.0.0.1:0", "--scene-dir"])
        .arg(&empty)
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("festival.toml") && err.contains("missing"),
        "stderr: {err}"
    );
}

#[test]
fn sigterm_closes_every_websocket_with_a_close_frame_and_exits_cleanly() {
    let dir = scenes();
    let (mut child, addr) = serve(&dir);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(async {
        use futures_util::{SinkExt, StreamExt};
        use tokio_tungstenite::tungstenite::Message;
        let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws"))
            .await
            .expect("connect");
        let hello = kitefest_protocol::msg::ClientMsg::Hello {
            version: kitefest_protocol::PROTOCOL_VERSION,
            name: "t".into(),
            room: "festival".into(),
            passcode: None,
            role: kitefest_protocol::msg::Role::Spectator,
            resume_token: None,
            color: None,
        };
        ws.send(Message::Binary(
            kitefest_protocol::codec::encode_client(&hello).into(),
        ))
        .await
        .expect("hello");
        // Wait for the welcome, then ask the server to stop.
        let _ = ws.next().await.expect("welcome").expect("welcome");
        let status = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status()
            .expect("kill");
        assert!(status.success());
        let mut close = None;
        while let Ok(Some(Ok(m))) = tokio::time::timeout(Duration::from_secs(10), ws.next()).await {
            if let Message::Close(c) = m {
                close = c;
                break;
            }
        }
        let close = close.expect("a close frame after SIGTERM");
        assert_eq!(u16::from(close.code), 1001);
        assert!(
            close.reason.starts_with("shutting_down"),
            "{}",
            close.reason
        );
    });
    let status = child.wait().expect("wait");
    assert!(
        status.success(),
        "kitefest serve exits 0 after SIGTERM: {status}"
    );
}
