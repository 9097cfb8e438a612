//! The server's own figures for the room under load, read from its `/metrics` (Prometheus text)
//! at the end of the window: tick duration quantiles and dropped snapshots.

use std::time::Duration;

use serde::Serialize;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::http::Uri;

#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct ServerFigures {
    /// Rolling tick duration quantiles over the server's last 600 ticks, ms.
    pub tick_ms_p50: Option<f64>,
    pub tick_ms_p99: Option<f64>,
    pub tick_ms_max: Option<f64>,
    pub snapshots_dropped_total: Option<f64>,
    pub ticks_late_total: Option<f64>,
}

/// `GET /metrics` on the WebSocket URL's host; `None` when the server does not answer.
pub async fn scrape(ws_url: &str, room: &str) -> Option<ServerFigures> {
    Some(parse(&fetch_text(ws_url).await?, room))
}

/// The value of the series `name{labels}` in Prometheus text (`labels` as written between
/// the braces, empty for none).
pub fn value(text: &str, name: &str, labels: &str) -> Option<f64> {
    let key = match labels {
        "" => format!("{name} "),
        l => format!("{name}{{{l}}} "),
    };
    text.lines()
        .find_map(|l| l.strip_prefix(key.as_str())?.trim().parse().ok())
}

/// The text of `GET /metrics` on the WebSocket URL's host.
pub async fn fetch_text(ws_url: &str) -> Option<String> {
    let uri: Uri = ws_url.parse().ok()?;
    let authority = uri.authority()?.as_str().to_string();
    let fetch = async {
        let mut s = tokio::net::TcpStream::connect(&authority).await.ok()?;
        let req =
            format!("GET /metrics HTTP/1.0\r\nHost: {authority}\r\nConnection: close\r\n\r\n");
        s.write_all(req.as_bytes()).await.ok()?;
        let mut body = Vec::new();
        s.read_to_end(&mut body).await.ok()?;
        String::from_utf8(body).ok()
    };
    tokio::time::timeout(Duration::from_secs(3), fetch)
        .await
        .ok()?
}

fn parse(text: &str, room: &str) -> ServerFigures {
    let value = |name: &str, extra: &str| -> Option<f64> {
        let key = format!("{name}{{room=\"{room}\"{extra}}} ");
        text.lines()
            .find_map(|l| l.strip_prefix(key.as_str())?.trim().parse().ok())
    };
    let ms = |q: &str| {
        value(
            "kitefest_tick_duration_rolling_seconds",
            &format!(",quantile=\"{q}\""),
        )
        .map(|s| s * 1e3)
    };
    ServerFigures {
        tick_ms_p50: ms("0.5"),
        tick_ms_p99: ms("0.99"),
        tick_ms_max: ms("1"),
        snapshots_dropped_total: value("kitefest_snapshots_dropped_total", ""),
        ticks_late_total: value("kitefest_ticks_late_total", ""),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_rooms_figures_from_prometheus_text() {
        let text = "HTTP/1.0 200 OK\r\n\r\n# HELP x\n\
            kitefest_tick_duration_rolling_seconds{room=\"other\",quantile=\"0.99\"} 0.5\n\
            kitefest_tick_duration_rolling_seconds{room=\"festival\",quantile=\"0.99\"} 0.0021\n\
            kitefest_snapshots_dropped_total{room=\"festival\"} 3\n";
        let f = parse(text, "festival");
        assert_eq!(f.tick_ms_p99, Some(2.1));
        assert_eq!(f.snapshots_dropped_total, Some(3.0));
        assert_eq!(f.tick_ms_p50, None);
    }
}
