//! `kitefest fly`: fly a kite from a terminal. Keys pull the string; a live view shows height,
//! line length, tension, line angle and ping. The terminal is restored on exit and on error.
//!
//! Keys: Up / w reel in, Down / s reel out, Left / a and Right / d move the hand across the wind,
//! Space tugs, q / Esc / Ctrl-C quits.

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::Context;
use crossterm::event::{self, Event as TermEvent, KeyCode, KeyEventKind, KeyModifiers};
use crossterm::{cursor, execute, queue, style, terminal};
use kitefest_protocol::msg::{ErrorCode, Input, Role};
use kitefest_protocol::quant::KiteState;
use tokio::sync::mpsc;

use crate::client::{Client, Incoming, JoinParams};

#[derive(clap::Args)]
pub struct FlyArgs {
    /// WebSocket URL of the server.
    #[arg(long, default_value = "ws://127.0.0.1:8080/ws")]
    pub url: String,
    /// Room to join (festival, thesis-single, ...; the server's welcome lists them).
    #[arg(long, default_value = "festival")]
    pub room: String,
    /// Name shown above your kite.
    #[arg(long, default_value = "terminal")]
    pub name: String,
    /// Passcode of a room that has one (the server's --passcode ROOM=CODE).
    #[arg(long)]
    pub passcode: Option<String>,
}

/// Reel speed while a reel key is held, m/s.
const REEL_RATE_M_S: f32 = 2.0;
/// Hand speed across the wind while a move key is held, m/s.
const HAND_SPEED_M_S: f32 = 1.5;
/// Terminals repeat a held key every ~30-100 ms; a key counts as held this long after its last
/// press (terminals send no key releases).
const HOLD: Duration = Duration::from_millis(180);
/// How long a tug lasts.
const TUG: Duration = Duration::from_millis(200);
/// Inputs are sent at this period while anything is held, and once when it is released.
const INPUT_PERIOD: Duration = Duration::from_millis(50);
const REDRAW_PERIOD: Duration = Duration::from_millis(100);
const PING_PERIOD: Duration = Duration::from_secs(1);

pub fn run(a: FlyArgs) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async {
        let params = JoinParams {
            url: a.url.clone(),
            room: a.room.clone(),
            name: a.name.clone(),
            role: Role::Pilot,
            passcode: a.passcode.clone(),
            resume_token: None,
        };
        let client = Client::join(&params).await?;
        let _term = TerminalGuard::enter()?;
        fly(client, &params).await
    })
}

/// Raw mode and the alternate screen for as long as it lives; dropped on return, on `?` and
/// on unwinding.
struct TerminalGuard;

impl TerminalGuard {
    fn enter() -> anyhow::Result<Self> {
        terminal::enable_raw_mode().context("the terminal does not support raw mode")?;
        let guard = TerminalGuard;
        execute!(
            std::io::stdout(),
            terminal::EnterAlternateScreen,
            cursor::Hide
        )?;
        Ok(guard)
    }
}

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        let _ = execute!(
            std::io::stdout(),
            cursor::Show,
            terminal::LeaveAlternateScreen
        );
        let _ = terminal::disable_raw_mode();
    }
}

enum Key {
    ReelIn,
    ReelOut,
    Left,
    Right,
    Tug,
    Quit,
}

/// Reads keys on a blocking thread (crossterm's reader is blocking) until the receiver goes.
fn spawn_key_reader() -> mpsc::Receiver<Key> {
    let (tx, rx) = mpsc::channel(64);
    std::thread::spawn(move || loop {
        match event::poll(Duration::from_millis(100)) {
            Ok(true) => {}
            Ok(false) => {
                if tx.is_closed() {
                    return;
                }
                continue;
            }
            Err(_) => return,
        }
        let Ok(TermEvent::Key(k)) = event::read() else {
            continue;
        };
        if k.kind == KeyEventKind::Release {
            continue;
        }
        let key = match k.code {
            KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => Key::Quit,
            KeyCode::Up | KeyCode::Char('w') => Key::ReelIn,
            KeyCode::Down | KeyCode::Char('s') => Key::ReelOut,
            KeyCode::Left | KeyCode::Char('a') => Key::Left,
            KeyCode::Right | KeyCode::Char('d') => Key::Right,
            KeyCode::Char(' ') => Key::Tug,
            KeyCode::Char('q') | KeyCode::Esc => Key::Quit,
            _ => continue,
        };
        if tx.blocking_send(key).is_err() {
            return;
        }
    });
    rx
}

/// What the pilot is doing: the last time each key was pressed.
#[derive(Default)]
struct Controls {
    reel: Option<(f32, Instant)>,
    across: Option<(f32, Instant)>,
    tug_until: Option<Instant>,
}

impl Controls {
    fn input(&self, now: Instant) -> Input {
        let held = |k: Option<(f32, Instant)>| match k {
            Some((v, t)) if now - t < HOLD => v,
            _ => 0.0,
        };
        Input {
            seq: 0,
            hand_target: None,
            hand_velocity: Some([0.0, 0.0, held(self.across) * HAND_SPEED_M_S]),
            reel_rate_m_s: held(self.reel) * REEL_RATE_M_S,
            tug: if self.tug_until.is_some_and(|t| now < t) {
                1.0
            } else {
                0.0
            },
        }
    }
}

/// Figures of the live view.
#[derive(Default)]
struct View {
    rtt: Option<Duration>,
    snapshots: u64,
    rate_hz: f64,
    last_error: Option<String>,
    events: EventLog,
    last_input: Input,
}

/// How long an event line stays on screen, and how many are shown at once.
const EVENT_SHOWN_FOR: Duration = Duration::from_secs(8);
const EVENTS_SHOWN: usize = 3;

/// The room's recent events, newest last; a line goes when it is older than
/// [`EVENT_SHOWN_FOR`] or when [`EVENTS_SHOWN`] newer ones came after it.
#[derive(Default)]
struct EventLog {
    lines: std::collections::VecDeque<(Instant, String)>,
}

impl EventLog {
    fn push(&mut self, at: Instant, line: String) {
        self.lines.push_back((at, line));
        while self.lines.len() > EVENTS_SHOWN {
            self.lines.pop_front();
        }
    }

    /// The lines still fresh at `now`, oldest first; stale ones are dropped.
    fn fresh(&mut self, now: Instant) -> impl Iterator<Item = &str> {
        self.lines
            .retain(|(at, _)| now.saturating_duration_since(*at) < EVENT_SHOWN_FOR);
        self.lines.iter().map(|(_, l)| l.as_str())
    }
}

/// Whether a connection that ended so is worth resuming: it dropped, or the server gave up on
/// a slow reader; not when the server refused what this client sent or shut down.
fn resumable(end: &Incoming) -> bool {
    match end {
        Incoming::Closed(_) => true,
        Incoming::Error { code, .. } => *code == ErrorCode::TooSlow,
        _ => false,
    }
}

async fn fly(mut client: Client, params: &JoinParams) -> anyhow::Result<()> {
    let mut keys = spawn_key_reader();
    let mut controls = Controls::default();
    let mut view = View::default();
    let mut inputs = tokio::time::interval(INPUT_PERIOD);
    // A task that was not scheduled for a while sends one input, not the backlog of ticks.
    inputs.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut redraw = tokio::time::interval(REDRAW_PERIOD);
    let mut pings = tokio::time::interval(PING_PERIOD);
    let mut rate_window = (Instant::now(), 0u64);
    let mut sent_idle = false;
    loop {
        tokio::select! {
            // A key from the terminal.
            key = keys.recv() => {
                let now = Instant::now();
                match key {
                    None | Some(Key::Quit) => break,
                    Some(Key::ReelIn) => controls.reel = Some((-1.0, now)),
                    Some(Key::ReelOut) => controls.reel = Some((1.0, now)),
                    Some(Key::Left) => controls.across = Some((-1.0, now)),
                    Some(Key::Right) => controls.across = Some((1.0, now)),
                    Some(Key::Tug) => controls.tug_until = Some(now + TUG),
                }
            }
            // Send the controls while they are active, and once more when released.
            _ = inputs.tick() => {
                let input = controls.input(Instant::now());
                let idle = input == Input { hand_velocity: Some([0.0; 3]), ..Input::default() };
                if !idle || !sent_idle {
                    client.send_input(input).await?;
                    view.last_input = input;
                }
                sent_idle = idle;
            }
            _ = pings.tick() => client.ping().await?,
            _ = redraw.tick() => {
                let (t0, n0) = rate_window;
                let dt = t0.elapsed().as_secs_f64();
                if dt >= 1.0 {
                    view.rate_hz = (view.snapshots - n0) as f64 / dt;
                    rate_window = (Instant::now(), view.snapshots);
                }
                draw(&client, &mut view)?;
            }
            // The next server message.
            msg = client.recv() => match msg.unwrap_or_else(|e| Incoming::Closed(format!("{e:#}"))) {
                Incoming::Snapshot { .. } => view.snapshots += 1,
                Incoming::Pong { rtt } => view.rtt = Some(rtt),
                Incoming::BadSnapshot { error, .. } => view.last_error = Some(error.to_string()),
                Incoming::Events(ev) => {
                    let now = Instant::now();
                    for e in &ev {
                        view.events.push(now, describe_event(e));
                    }
                }
                end if resumable(&end) && client.welcome().resume_token.is_some() => {
                    // The connection dropped: take the session up again with its token.
                    view.last_error = Some(format!("connection lost ({end:?}), resuming"));
                    draw(&client, &mut view)?;
                    let kite = client.welcome().kite_id;
                    let welcome = client.welcome().clone();
                    client = Client::resume(&welcome, params).await?;
                    let said = if client.welcome().kite_id == kite {
                        "resumed: same kite"
                    } else {
                        "the grace period had run out: a new kite"
                    };
                    view.events.push(Instant::now(), said.into());
                }
                Incoming::Error { code, message } => {
                    anyhow::bail!("the server refused: {code:?}: {message}")
                }
                Incoming::Closed(reason) => anyhow::bail!("{reason}"),
            },
        }
    }
    client.close().await;
    Ok(())
}

fn describe_event(e: &kitefest_protocol::msg::Event) -> String {
    use kitefest_protocol::msg::Event;
    match e {
        Event::Joined { name, .. } => format!("{name} joined"),
        Event::Left { player_id } => format!("player {player_id} left"),
        Event::KiteAdded { kite } => format!("kite {} ({}) launched", kite.id, kite.name),
        Event::KiteRemoved { kite_id } => format!("kite {kite_id} landed"),
        Event::KiteReset { kite_id, reason } => format!("kite {kite_id} reset: {reason}"),
        Event::PilotStatus { kite_id, status } => format!("kite {kite_id}: {status:?}"),
    }
}

/// Where the pilot's hand is: downwind, height and across (Left/Right move it across).
fn hand_line(hand: [f32; 3]) -> String {
    let across = match hand[2] {
        z if z > 0.05 => format!("{z:.1} m right"),
        z if z < -0.05 => format!("{:.1} m left", -z),
        _ => "centre".to_string(),
    };
    format!(
        "hand           {across}, {:.1} m high, {:.1} m downwind",
        hand[1], hand[0]
    )
}

/// Elevation of the line at the hand over the horizontal, degrees (from the first control
/// segment), and of the kite seen from the hand.
fn line_angles_deg(k: &KiteState) -> (f64, f64) {
    let elevation = |a: [f32; 3], b: [f32; 3]| {
        let d = [0, 1, 2].map(|i| (b[i] - a[i]) as f64);
        d[1].atan2(d[0].hypot(d[2])).to_degrees()
    };
    let at_hand = match k.line.get(1) {
        Some(p) => elevation(k.hand, *p),
        None => elevation(k.hand, k.position),
    };
    (at_hand, elevation(k.hand, k.position))
}

fn draw(client: &Client, view: &mut View) -> anyhow::Result<()> {
    let mut out = std::io::stdout();
    let w = client.welcome();
    let mut lines = vec![format!(
        "kitefest fly: room {} ({}), player {}",
        w.room.name, w.room.description, w.player_id
    )];
    let latest = client.decoder.latest();
    let mine = w
        .kite_id
        .and_then(|id| latest.and_then(|(_, s)| s.kites.iter().find(|k| k.id == id)));
    match (latest, mine) {
        (Some((tick, state)), Some(k)) => {
            let (at_hand, to_kite) = line_angles_deg(k);
            let info = client.decoder.kite_info(k.id);
            lines.push(format!(
                "tick {tick}   your kite {} {} {}   kites in the sky {}",
                k.id,
                info.map_or("", |i| i.name.as_str()),
                info.map_or("", |i| i.color.as_str()),
                state.kites.len()
            ));
            lines.push(format!(
                "kite height    {:8.2} m above the ground",
                k.position[1]
            ));
            lines.push(format!(
                "line out       {:8.2} m from hand to kite",
                k.line_length_m
            ));
            lines.push(hand_line(k.hand));
            lines.push(format!("tension        {:8.1} N", k.tension_hand_n));
            lines.push(format!(
                "line angle     {at_hand:8.1} deg at the hand, kite at {to_kite:.1} deg"
            ));
        }
        (Some(_), None) => lines.push("your kite is not in the sky yet".into()),
        _ => lines.push("waiting for the first snapshot".into()),
    }
    lines.push(format!(
        "ping           {}",
        view.rtt
            .map_or("-".into(), |r| format!("{:.1} ms", r.as_secs_f64() * 1e3))
    ));
    lines.push(format!("snapshots      {:8.1} /s", view.rate_hz));
    lines.push(format!(
        "wind (10 m)    {:8.1} m/s",
        w.room.wind_m_s.iter().map(|c| c * c).sum::<f32>().sqrt()
    ));
    let i = view.last_input;
    lines.push(format!(
        "input          reel {:+.1} m/s, hand {:+.1} m/s, tug {:.0}",
        i.reel_rate_m_s,
        i.hand_velocity.map_or(0.0, |v| v[2]),
        i.tug
    ));
    for (n, e) in view.events.fresh(Instant::now()).enumerate() {
        let label = if n == 0 { "events" } else { "" };
        lines.push(format!("{label:<15}{e}"));
    }
    if let Some(e) = &view.last_error {
        lines.push(format!("last error     {e}"));
    }
    lines.push(String::new());
    lines.push("Up/w reel in  Down/s reel out  Left/a Right/d move hand  Space tug  q quit".into());
    queue!(out, terminal::Clear(terminal::ClearType::All))?;
    for (row, l) in lines.iter().enumerate() {
        queue!(out, cursor::MoveTo(0, row as u16), style::Print(l))?;
    }
    out.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn held_keys_expire_and_a_tug_is_short() {
        let t0 = Instant::now();
        let c = Controls {
            reel: Some((-1.0, t0)),
            across: Some((1.0, t0)),
            tug_until: Some(t0 + TUG),
        };
        let now = c.input(t0 + Duration::from_millis(10));
        assert_eq!(now.reel_rate_m_s, -REEL_RATE_M_S);
        assert_eq!(now.hand_velocity, Some([0.0, 0.0, HAND_SPEED_M_S]));
        assert_eq!(now.tug, 1.0);
        let later = c.input(t0 + HOLD + TUG);
        assert_eq!((later.reel_rate_m_s, later.tug), (0.0, 0.0));
    }

    #[test]
    fn event_lines_go_when_stale_or_pushed_out() {
        let t0 = Instant::now();
        let mut log = EventLog::default();
        log.push(t0, "a".into());
        log.push(t0 + Duration::from_secs(5), "b".into());
        let now: Vec<String> = log
            .fresh(t0 + Duration::from_secs(6))
            .map(String::from)
            .collect();
        assert_eq!(now, ["a", "b"]);
        let later: Vec<String> = log
            .fresh(t0 + EVENT_SHOWN_FOR + Duration::from_secs(1))
            .map(String::from)
            .collect();
        assert_eq!(later, ["b"], "the 9 s old line is gone");
        for n in 0..5 {
            log.push(t0 + Duration::from_secs(6), format!("{n}"));
        }
        assert_eq!(log.fresh(t0 + Duration::from_secs(7)).count(), EVENTS_SHOWN);
    }

    #[test]
    fn the_hand_line_says_which_side() {
        assert!(hand_line([0.0, 1.0, -2.0]).contains("2.0 m left"));
        assert!(hand_line([0.0, 1.0, 1.5]).contains("1.5 m right"));
        assert!(hand_line([0.0, 1.0, 0.0]).contains("centre"));
    }

    #[test]
    fn a_kite_straight_above_the_hand_has_a_90_degree_line() {
        let k = KiteState {
            hand: [0.0, 1.0, 0.0],
            position: [0.0, 31.0, 0.0],
            line: vec![[0.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 31.0, 0.0]],
            ..Default::default()
        };
        let (at_hand, to_kite) = line_angles_deg(&k);
        assert!((at_hand - 45.0).abs() < 1e-9 && (to_kite - 90.0).abs() < 1e-9);
    }
}
