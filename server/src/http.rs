//! The axum router and [`run`]: `/` the web client, `/ws` the WebSocket, `/healthz`,
//! `/metrics` (Prometheus text).

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::ws::WebSocketUpgrade;
use axum::extract::{ConnectInfo, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use tokio::net::TcpListener;
use tokio::sync::{mpsc, watch};
use tower_http::services::ServeDir;

use crate::config::{ConfigError, ServerConfig};
use crate::connection::{self, ConnContext};
use crate::edge_io::{EdgeSettings, GuardedListener, Peer};
use crate::metrics::{self, ServerMetrics};
use crate::rate_limit::AddressThrottle;
use crate::rooms::{RoomError, Rooms};
use prometheus_client::registry::Registry;

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error("configuration: {0}")]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Room(#[from] RoomError),
    #[error("serving HTTP: {0}")]
    Io(#[from] std::io::Error),
}

#[derive(Clone)]
struct AppState {
    ctx: ConnContext,
    /// This server's metrics (several servers in one process keep theirs apart).
    registry: Arc<Registry>,
}

/// Validates `config`, opens the default room, then serves as [`Server::serve`] does.
pub async fn run(
    listener: TcpListener,
    config: ServerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    Server::new(config)?.serve(listener, shutdown).await
}

/// A server whose configuration is checked and whose default room runs, not yet serving.
pub struct Server {
    rooms: Arc<Rooms>,
}

impl Server {
    /// Validates `config` and opens the default room (`festival`, or the first of
    /// `config.rooms`): a missing scene is an error here rather than at the first join.
    pub fn new(config: ServerConfig) -> Result<Server, ServerError> {
        config.validate()?;
        let rooms = Arc::new(Rooms::new(Arc::new(config)));
        rooms.get_or_open(rooms.default_room())?;
        Ok(Server { rooms })
    }

    /// A server over rooms made elsewhere (an edge's mirrors, [`crate::cluster::edge`]);
    /// opens the default room.
    pub fn with_rooms(rooms: Arc<Rooms>) -> Result<Server, ServerError> {
        rooms.config().validate()?;
        rooms.get_or_open(rooms.default_room())?;
        Ok(Server { rooms })
    }

    /// Room names clients may join.
    pub fn rooms(&self) -> Vec<String> {
        self.rooms.available()
    }

    /// Serves on `listener` until `shutdown` completes, then closes every WebSocket with
    /// `shutting_down` (waiting at most `limits.shutdown_grace`) and stops the rooms.
    pub async fn serve(
        self,
        listener: TcpListener,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> Result<(), ServerError> {
        let rooms = self.rooms;
        let limits = rooms.config().limits.clone();
        let grace = limits.shutdown_grace;
        let web_dir = rooms.config().web_dir.clone();
        let (down_tx, down_rx) = watch::channel(false);
        let (alive_tx, mut alive_rx) = mpsc::channel::<()>(1);
        let server_metrics = Arc::new(ServerMetrics::default());
        let listener = GuardedListener {
            tcp: listener,
            settings: EdgeSettings {
                upgrade_timeout: limits.upgrade_timeout,
                socket_send_buffer_bytes: limits.socket_send_buffer_bytes,
                upgrade_timeouts: server_metrics.upgrade_timeouts.clone(),
            },
        };
        let state = AppState {
            registry: Arc::new(metrics::registry(&server_metrics, rooms.clone())),
            ctx: ConnContext {
                rooms: rooms.clone(),
                metrics: server_metrics,
                shutdown: down_rx,
                alive: alive_tx,
                passcode_throttle: Arc::new(AddressThrottle::new(
                    limits.passcode_attempts_per_s,
                    limits.passcode_attempts_burst,
                )),
                started: tokio::time::Instant::now(),
            },
        };
        let app = router(state, &web_dir).into_make_service_with_connect_info::<Peer>();
        let trim = tokio::spawn(crate::metrics::trim_memory_every(MEMORY_TRIM_PERIOD));
        let served = axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                shutdown.await;
                let _ = down_tx.send(true);
            })
            .await;
        // The router (and its state's `alive` sender) is gone; every connection holds a clone.
        let _ = tokio::time::timeout(grace + Duration::from_secs(1), alive_rx.recv()).await;
        let rooms_to_stop = rooms.clone();
        let _ = tokio::task::spawn_blocking(move || rooms_to_stop.stop_all()).await;
        trim.abort();
        served?;
        Ok(())
    }
}

/// How often a server hands the allocator's free pages back to the system
/// ([`crate::metrics::trim_memory_every`]).
const MEMORY_TRIM_PERIOD: Duration = Duration::from_secs(30);

fn router(state: AppState, web_dir: &std::path::Path) -> Router {
    Router::new()
        .route("/ws", get(ws_upgrade))
        .route("/healthz", get(|| async { "ok\n" }))
        .route("/metrics", get(metrics_text))
        .fallback_service(ServeDir::new(web_dir))
        .with_state(state)
}

/// Bytes a WebSocket read asks the socket for at most (see `ws_upgrade`).
const READ_BUFFER_BYTES: usize = 4096;

async fn ws_upgrade(
    ws: WebSocketUpgrade,
    ConnectInfo(peer): ConnectInfo<Peer>,
    State(state): State<AppState>,
) -> Response {
    let max = state.ctx.rooms.config().limits.ws_max_message_bytes;
    let ctx = state.ctx.clone();
    // From here on the connection task keeps the deadlines (hello, idle).
    peer.guard.mark_upgraded();
    let ip = peer.addr.ip();
    ws.max_message_size(max)
        .max_frame_size(max)
        // Frames are written one at a time and awaited: the write buffer never holds a backlog.
        .write_buffer_size(0)
        // Each read attempt zeroes up to this much of the read buffer before reading, also
        // when nothing has arrived (a connection is polled for reads on every snapshot it is
        // sent): the default 128 KiB made that memset the server's largest cost with 1 000
        // clients. Client messages are small; a larger frame is still read, in pieces.
        .read_buffer_size(READ_BUFFER_BYTES)
        .on_upgrade(move |socket| connection::serve(socket, ctx, ip))
}

async fn metrics_text(State(state): State<AppState>) -> impl IntoResponse {
    let body = metrics::render(&state.registry);
    ([(header::CONTENT_TYPE, metrics::CONTENT_TYPE)], body)
}
