//! Thin WebSocket client shared by `fly` and `bots`: connect, hello, welcome, then a stream of
//! decoded messages. Snapshots are decoded against the baselines kept in the protocol's
//! [`SnapshotDecoder`] (sans-IO, tested in memory there) and acknowledged as they arrive.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use futures_util::{FutureExt, SinkExt, StreamExt};
use kitefest_protocol::client_state::{SnapshotDecoder, SnapshotError};
use kitefest_protocol::codec::{self, MAX_SERVER_MSG_BYTES};
use kitefest_protocol::msg::{ClientMsg, ErrorCode, Event, Input, Role, ServerMsg, Welcome};
use kitefest_protocol::{Tick, PROTOCOL_VERSION};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

/// How long a connection may take to be welcomed.
const WELCOME_TIMEOUT: Duration = Duration::from_secs(10);
/// A client that is behind acknowledges at least every this many snapshots (30 a second: 4 a
/// second, well inside the server's inbound rate).
const ACK_AT_LEAST_EVERY: u32 = 8;
/// Time between attempts to resume a dropped session.
const RESUME_RETRY: Duration = Duration::from_millis(500);

/// What a client asks for in its hello.
#[derive(Debug, Clone)]
pub struct JoinParams {
    pub url: String,
    pub room: String,
    pub name: String,
    pub role: Role,
    pub passcode: Option<String>,
    /// The resume token of an earlier welcome, to take that session up again.
    pub resume_token: Option<String>,
}

/// A message from the server, after decoding.
#[derive(Debug)]
pub enum Incoming {
    /// A snapshot was decoded (the state is in [`Client::decoder`]) and acknowledged.
    Snapshot {
        /// The room tick the snapshot was taken at.
        tick: Tick,
        keyframe: bool,
        ack_input: u32,
    },
    /// A snapshot that could not be decoded (not acknowledged).
    BadSnapshot {
        tick: Tick,
        error: SnapshotError,
    },
    Events(Vec<Event>),
    /// Answer to [`Client::ping`]: the measured round trip.
    Pong {
        rtt: Duration,
    },
    /// The server refused something and is closing the connection.
    Error {
        code: ErrorCode,
        message: String,
    },
    /// The connection closed (the reason, if the server gave one).
    Closed(String),
}

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

pub struct Client {
    ws: Ws,
    pub decoder: SnapshotDecoder,
    next_seq: u32,
    pings: HashMap<u64, Instant>,
    next_nonce: u64,
    /// Newest decoded snapshot tick not yet acknowledged: snapshots that arrive together are
    /// acknowledged once, for the newest, which keeps a client that fell behind under the
    /// server's inbound message rate.
    pending_ack: Option<Tick>,
    /// Snapshots taken since the last acknowledgement went out: a client that is behind (a
    /// message always waiting) still acknowledges every [`ACK_AT_LEAST_EVERY`], so the server
    /// does not close it as idle.
    unacked: u32,
    /// WebSocket payload bytes received since connecting.
    pub bytes_received: u64,
    /// Whether snapshot payloads are decoded against their baselines (the default); `false`:
    /// only the snapshot message around them is read (tick, keyframe, input echo) and
    /// acknowledged, which is what a load-test bot needs to count them, at a fraction of the
    /// CPU time.
    pub decode_payloads: bool,
}

impl Client {
    /// Connects, says hello and waits for the welcome; a refusal is an error naming the code.
    pub async fn join(p: &JoinParams) -> anyhow::Result<Client> {
        // Each read attempt zeroes up to `read_buffer_size` bytes first; the default 128 KiB
        // made that memset a large part of a load-test bot's CPU time. A snapshot is about
        // 1 KB, a keyframe of 200 kites about 13 KB (read in pieces).
        let config = WebSocketConfig::default()
            .max_message_size(Some(MAX_SERVER_MSG_BYTES))
            .read_buffer_size(16 * 1024);
        let (mut ws, _) = tokio_tungstenite::connect_async_with_config(&p.url, Some(config), true)
            .await
            .with_context(|| format!("connecting to {}", p.url))?;
        let hello = ClientMsg::Hello {
            version: PROTOCOL_VERSION,
            name: p.name.clone(),
            room: p.room.clone(),
            passcode: p.passcode.clone(),
            role: p.role,
            resume_token: p.resume_token.clone(),
            color: None,
        };
        ws.send(Message::binary(codec::encode_client(&hello)))
            .await?;
        let mut bytes_received = 0;
        let welcome = tokio::time::timeout(WELCOME_TIMEOUT, async {
            loop {
                match ws.next().await {
                    Some(Ok(Message::Binary(b))) => {
                        bytes_received += b.len() as u64;
                        match codec::decode_server(&b)? {
                            ServerMsg::Welcome(w) => return Ok(w),
                            ServerMsg::Error { code, message } => {
                                bail!("server refused the hello: {code:?}: {message}")
                            }
                            _ => {}
                        }
                    }
                    Some(Ok(Message::Close(f))) => {
                        bail!("server closed before the welcome: {}", close_reason(f))
                    }
                    Some(Ok(_)) => {}
                    Some(Err(e)) => return Err(e.into()),
                    None => bail!("connection ended before the welcome"),
                }
            }
        })
        .await
        .context("no welcome within 10 s")??;
        Ok(Client {
            ws,
            decoder: SnapshotDecoder::new(welcome),
            next_seq: 1,
            pings: HashMap::new(),
            next_nonce: 1,
            pending_ack: None,
            unacked: 0,
            bytes_received,
            decode_payloads: true,
        })
    }

    pub fn welcome(&self) -> &Welcome {
        self.decoder.welcome()
    }

    /// After the connection welcomed with `w` dropped: joins again with its resume token,
    /// retrying every half second while the room's grace period lasts. The new client flies
    /// the same kite when its welcome's `kite_id` is the old one (the room gives a new kite
    /// when the grace has run out).
    pub async fn resume(w: &Welcome, p: &JoinParams) -> anyhow::Result<Client> {
        let Some(token) = w.resume_token.clone() else {
            bail!("this session has no resume token");
        };
        let params = JoinParams {
            name: w.name.clone(),
            resume_token: Some(token),
            ..p.clone()
        };
        let until = Instant::now() + Duration::from_secs_f32(w.resume_grace_s.max(0.0));
        loop {
            match Client::join(&params).await {
                Ok(c) => return Ok(c),
                Err(e) if Instant::now() >= until => {
                    return Err(e.context("no resume within the grace period"))
                }
                Err(e) => tracing::debug!("resume failed, retrying: {e:#}"),
            }
            tokio::time::sleep(RESUME_RETRY).await;
        }
    }

    /// Drops the TCP connection without a close frame (as a network failure would): the
    /// server holds a pilot's session for a resume.
    pub fn abort(self) {
        if let MaybeTlsStream::Plain(s) = self.ws.get_ref() {
            // A zero linger makes the close a reset, as when a cable is pulled (deprecated in
            // tokio because it blocks on close when non-zero; zero does not block).
            #[allow(deprecated)]
            let _ = s.set_linger(Some(Duration::ZERO));
        }
        drop(self);
    }

    /// The next server message. Snapshots are decoded here and acknowledged as soon as no
    /// further message is already waiting. Cancel-safe: an acknowledgement interrupted by
    /// cancellation stays pending and is sent by the next call.
    pub async fn recv(&mut self) -> anyhow::Result<Incoming> {
        loop {
            if self.unacked >= ACK_AT_LEAST_EVERY {
                if let Some(tick) = self.pending_ack {
                    self.send(&ClientMsg::Ack { tick }).await?;
                    self.pending_ack = None;
                }
                self.unacked = 0;
            }
            let next = match self.ws.next().now_or_never() {
                Some(ready) => ready,
                None => {
                    if let Some(tick) = self.pending_ack {
                        self.send(&ClientMsg::Ack { tick }).await?;
                        self.pending_ack = None;
                        self.unacked = 0;
                    }
                    self.ws.next().await
                }
            };
            let msg = match next {
                None => return Ok(Incoming::Closed("connection ended".into())),
                Some(Err(e)) => return Ok(Incoming::Closed(format!("connection error: {e}"))),
                Some(Ok(m)) => m,
            };
            let bytes = match msg {
                Message::Binary(b) => b,
                Message::Close(f) => return Ok(Incoming::Closed(close_reason(f))),
                _ => continue,
            };
            self.bytes_received += bytes.len() as u64;
            let msg = codec::decode_server(&bytes).context("server message does not decode")?;
            return Ok(match msg {
                ServerMsg::Snapshot(s) if !self.decode_payloads => {
                    self.unacked += 1;
                    self.pending_ack = Some(self.pending_ack.map_or(s.tick, |t| t.max(s.tick)));
                    Incoming::Snapshot {
                        tick: s.tick,
                        keyframe: s.keyframe,
                        ack_input: s.ack_input,
                    }
                }
                ServerMsg::Snapshot(s) => match self.decoder.accept(&s) {
                    Ok(_) => {
                        self.unacked += 1;
                        self.pending_ack = Some(self.pending_ack.map_or(s.tick, |t| t.max(s.tick)));
                        Incoming::Snapshot {
                            tick: s.tick,
                            keyframe: s.keyframe,
                            ack_input: s.ack_input,
                        }
                    }
                    Err(error) => Incoming::BadSnapshot {
                        tick: s.tick,
                        error,
                    },
                },
                ServerMsg::Events { events, .. } => {
                    self.decoder.on_events(&events);
                    Incoming::Events(events)
                }
                ServerMsg::Pong { nonce } => match self.pings.remove(&nonce) {
                    Some(t) => Incoming::Pong { rtt: t.elapsed() },
                    None => continue,
                },
                ServerMsg::Error { code, message } => Incoming::Error { code, message },
                ServerMsg::Welcome(_) => continue,
            });
        }
    }

    /// Sends a pilot input; its `seq` is assigned here and returned.
    pub async fn send_input(&mut self, mut input: Input) -> anyhow::Result<u32> {
        input.seq = self.next_seq;
        self.next_seq += 1;
        self.send(&ClientMsg::Input(input)).await?;
        Ok(input.seq)
    }

    pub async fn ping(&mut self) -> anyhow::Result<()> {
        let nonce = self.next_nonce;
        self.next_nonce += 1;
        // Unanswered pings must not pile up on a server that never answers.
        if self.pings.len() > 64 {
            self.pings.clear();
        }
        self.pings.insert(nonce, Instant::now());
        self.send(&ClientMsg::Ping { nonce }).await
    }

    async fn send(&mut self, msg: &ClientMsg) -> anyhow::Result<()> {
        self.ws
            .send(Message::binary(codec::encode_client(msg)))
            .await?;
        Ok(())
    }

    /// Sends a close frame and waits briefly for the server's.
    pub async fn close(mut self) {
        let _ = self.ws.close(None).await;
        let _ = tokio::time::timeout(Duration::from_millis(500), async {
            while let Some(Ok(_)) = self.ws.next().await {}
        })
        .await;
    }
}

fn close_reason(f: Option<tokio_tungstenite::tungstenite::protocol::CloseFrame>) -> String {
    match f {
        Some(f) if !f.reason.is_empty() => format!("closed by the server: {}", f.reason),
        Some(f) => format!("closed by the server (code {})", u16::from(f.code)),
        None => "closed by the server".into(),
    }
}
