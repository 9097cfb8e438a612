// kitefest browser client: joins a room (the one in the URL, else the festival, as a pilot),
// draws the field in 3D at the display rate, and sends the pilot's string-pull input.
// Name and colour are kept in localStorage across visits; the room is kept in the URL; a
// resume token (when the server gives one) in sessionStorage, for the automatic reconnect.

import { CameraRig, DEFAULT_FOV, MODES, SPH_FOV } from './camera.js';
import { Connection, PROTOCOL_VERSIONS } from './connection.js';
import { Controls } from './controls.js';
import { Hud } from './hud.js';
import { SnapshotBuffer } from './interpolation.js';
import { Renderer, SPEED_RAMP } from './render.js';
import { SnapshotDecoder } from './snapshot_codec.js';

/** Inputs per second while the pilot is doing something; idle, one every IDLE_INPUT_S. */
const INPUT_HZ = 20;
const IDLE_INPUT_S = 1;
/** Seconds before reconnecting after the server closed the connection. */
const RECONNECT_S = 2;
/** At most this many view messages per second (protocol v2), and only when the camera moved. */
const VIEW_HZ = 10;
/** Refusals that the same hello would meet again: no automatic reconnect after these. */
const REFUSALS = new Set(['version_mismatch', 'no_such_room', 'wrong_passcode', 'room_full', 'protocol', 'malformed', 'too_large', 'busy']);
/** WebSocket close codes in words a guest understands. */
const CLOSE_WORDS = {
  1000: 'the server closed the connection',
  1001: 'the server is restarting or going away',
  1006: 'the connection to the server was lost',
  1011: 'the server ran into a problem',
  1012: 'the server is restarting',
  1013: 'the server is busy',
};

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);

const app = {
  canvas: $('view'),
  camera: new CameraRig(),
  buffer: new SnapshotBuffer(),
  hud: new Hud(),
  conn: null,
  decoder: null,
  welcome: null,
  /** id -> KiteInfo (shape, colour, name): from the welcome and kite_added events. */
  kiteInfo: new Map(),
  /** id -> "reconnecting" | "flying" (pilot_status events). */
  pilotStatus: new Map(),
  ownKiteId: null,
  /** The name the server gave this client (welcome.name), else the one asked for. */
  myName: null,
  /** The protocol version to ask for next (the newest a server has not refused). */
  version: Number(sessionStorage.getItem('kitefest.version')) || PROTOCOL_VERSIONS[0],
  /** Connections opened, joins the user asked for (the first load, the join button), welcomes
   * received and closes seen ([code, reason, error code]): the page's own state, tests read it. */
  connects: 0,
  joinsAsked: 0,
  closes: [],
  welcomes: 0,
  inputSeq: 0,
  lastInputS: 0,
  wasActive: false,
  /** The pilot's hand at rest (where it was when the kite first appeared): drag and key
   * offsets are added to it, and the hand goes back to it when they end. */
  handRest: null,
  /** True while the last input sent carried a hand target. */
  wasHandMoved: false,
  lastFrameS: performance.now() / 1000,
  /** Last error the server sent; shown until the next welcome. */
  lastError: null,
  lastView: null,
  lastViewS: 0,
  /** Views sent (protocol v2). */
  viewsSent: 0,
};
app.renderer = new Renderer(app.canvas, $('labels'), { antialias: wantAntialias(params.get('aa')) });
app.controls = new Controls(app.canvas);
app.controls.bindButtons({ reelIn: $('reel-in'), reelOut: $('reel-out'), tug: $('tug') });
// For the end-to-end test and for curious users in the console.
window.kitefest = app;

function wsUrl() {
  if (params.get('ws')) return params.get('ws');
  return `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`;
}

function joinSettings() {
  return {
    name: $('name').value.trim() || 'pilot',
    room: $('room').value || 'festival',
    role: $('spectate').checked ? 'spectator' : 'pilot',
    passcode: params.get('passcode'),
  };
}

/** Opens the connection; `automatic` for a reconnect the user did not ask for, `fallback`
 * for the same join asked again with an older protocol version. */
function connect(automatic = false, fallback = false) {
  if (app.conn) app.conn.close();
  clearTimeout(app.reconnectTimer);
  const hello = joinSettings();
  hello.version = app.version;
  hello.color = localStorage.getItem('kitefest.color') || null;
  hello.resumeToken = automatic ? sessionStorage.getItem(`kitefest.resume.${hello.room}`) : null;
  localStorage.setItem('kitefest.name', hello.name);
  setStatus(automatic ? `reconnecting to ${hello.room}…` : `joining ${hello.room}…`);
  app.connects++;
  if (!automatic && !fallback) app.joinsAsked++;
  app.automatic = automatic;
  app.buffer.reset(60);
  app.welcome = null;
  app.kiteInfo.clear();
  app.pilotStatus.clear();
  app.ownKiteId = null;
  app.handRest = null;
  app.lastError = null;
  app.lastView = null;
  const conn = new Connection(wsUrl(), hello, {
    // A connection we replaced may still deliver a few messages: only the current one counts.
    onWelcome: (w) => app.conn === conn && onWelcome(w, hello),
    onSnapshot: (s) => app.conn === conn && onSnapshot(conn, s),
    onEvents: (e) => app.conn === conn && onEvents(e),
    onError: (e) => {
      if (app.conn !== conn) return;
      app.lastError = e;
      if (e.code === 'version_mismatch' && nextVersion() !== null) return; // asked again on close
      setStatus(e.message || e.code, true);
    },
    onClose: (code, reason, byUs) => {
      if (byUs || app.conn !== conn) return;
      const err = app.lastError;
      app.closes.push([code, reason, err ? err.code : null]);
      if (err && err.code === 'version_mismatch' && nextVersion() !== null) {
        // An older server: ask again at once with the version before.
        app.version = nextVersion();
        connect(automatic, true);
        return;
      }
      // The error message is whole; a close reason may be cut to fit the close frame.
      const why = (err && err.message) || reason || CLOSE_WORDS[code] || 'the connection closed';
      if (err && REFUSALS.has(err.code)) {
        setStatus(`${why}. Pick a room and press join.`, true);
        const select = $('room');
        if (![...select.options].some((o) => o.value === 'festival')) select.add(new Option('festival'));
        showJoin(true);
        return;
      }
      setStatus(`${why}; reconnecting in ${RECONNECT_S} s…`, true);
      app.reconnectTimer = setTimeout(() => connect(true), RECONNECT_S * 1000);
    },
  });
  app.conn = conn;
}

function nextVersion() {
  const i = PROTOCOL_VERSIONS.indexOf(app.version);
  return i >= 0 && i + 1 < PROTOCOL_VERSIONS.length ? PROTOCOL_VERSIONS[i + 1] : null;
}

function onWelcome(w, hello) {
  app.welcomes++;
  app.welcome = w;
  app.lastError = null;
  sessionStorage.setItem('kitefest.version', String(app.version));
  app.ownKiteId = w.kite_id ?? null;
  app.myName = w.name || hello.name;
  app.handRest = null;
  app.buffer.reset(w.tick_hz || 60);
  app.decoder = new SnapshotDecoder(w.room);
  app.kiteInfo.clear();
  for (const k of w.room.kites) app.kiteInfo.set(k.id, k);
  const own = app.kiteInfo.get(app.ownKiteId);
  if (own && own.color) localStorage.setItem('kitefest.color', own.color);
  if (w.resume_token) sessionStorage.setItem(`kitefest.resume.${w.room.name}`, w.resume_token);
  app.camera.pilotFov = w.room.sph_wind ? SPH_FOV : DEFAULT_FOV;
  app.camera.snapNext = true;
  fillPicker(w.room);
  // The room goes into the URL, so a reload or a shared link lands in the same room.
  const url = new URL(location.href);
  url.searchParams.set('room', w.room.name);
  history.replaceState(null, '', url);
  const who = app.ownKiteId === null ? `watching ${w.room.name}` : `${app.myName} in ${w.room.name}`;
  $('who').textContent = who;
  setStatus(`${w.room.name}: ${w.room.description || ''}${app.ownKiteId === null ? ' (watching)' : ''}`);
  // An automatic reconnect leaves the picker as the user had it.
  if (!app.automatic) showJoin(false);
  if (!localStorage.getItem('kitefest.hinted') && app.ownKiteId !== null) $('hint').hidden = false;
}

/** Rooms with their descriptions and SPH wind (room_list), or bare names from older servers. */
function fillPicker(room) {
  const list = room.room_list && room.room_list.length
    ? room.room_list
    : [...new Set([room.name, ...(room.rooms || [])])].map((name) => ({ name, description: name === room.name ? room.description : '', sph_wind: name === room.name && room.sph_wind }));
  app.rooms = list;
  const select = $('room');
  select.replaceChildren(...list.map((r) => new Option(`${r.name}${r.sph_wind ? ' (SPH wind)' : ''}`, r.name, false, r.name === room.name)));
  select.value = room.name;
  describeRoom();
}

function describeRoom() {
  const r = (app.rooms || []).find((x) => x.name === $('room').value);
  $('room-desc').textContent = r
    ? `${r.description || 'no description'}${r.sph_wind ? ' · SPH wind: the air is simulated as particles around the kite' : ''}`
    : '';
}

function showJoin(show) {
  $('join').hidden = !show;
  $('rooms-button').setAttribute('aria-expanded', String(show));
}

function onSnapshot(conn, msg) {
  if (!app.decoder) return;
  let state;
  try {
    state = app.decoder.decode(msg);
  } catch (e) {
    // Without its baseline a delta cannot be read; not acking makes the server send a keyframe.
    console.warn('snapshot not decoded:', e.message);
    return;
  }
  conn.ack(msg.tick);
  app.buffer.push(state, performance.now() / 1000);
}

function onEvents(msg) {
  for (const e of msg.events || []) {
    if (e.kind === 'kite_added') app.kiteInfo.set(e.kite.id, e.kite);
    else if (e.kind === 'kite_removed') {
      app.kiteInfo.delete(e.kite_id);
      app.pilotStatus.delete(e.kite_id);
    } else if (e.kind === 'joined') setStatus(`${e.name} joined`);
    else if (e.kind === 'pilot_status') app.pilotStatus.set(e.kite_id, e.status);
    else if (e.kind === 'kite_reset') {
      app.buffer.forgetBefore(e.kite_id, msg.tick);
      const info = app.kiteInfo.get(e.kite_id);
      setStatus(`${info ? info.name : `kite ${e.kite_id}`} started again: ${e.reason}`);
    }
  }
}

function setStatus(text, error = false) {
  const el = $('status');
  el.textContent = text;
  el.classList.toggle('error', error);
}

function sendInput(nowS, ownKite) {
  if (!app.conn || app.ownKiteId === null || !app.welcome) return;
  const c = app.controls;
  const active = c.active();
  const due = nowS - app.lastInputS >= (active ? 1 / INPUT_HZ : IDLE_INPUT_S);
  // One more input right after the user lets go, so the server stops reeling at once.
  if (!due && !(app.wasActive && !active)) return;
  app.wasActive = active;
  app.lastInputS = nowS;
  if (ownKite && !app.handRest) app.handRest = ownKite.hand.slice();
  let handTarget = null;
  const offset = c.handOffset();
  if (offset && app.handRest) {
    handTarget = app.handRest.map((v, i) => v + offset[i]);
    app.wasHandMoved = true;
  } else if (app.wasHandMoved && app.handRest) {
    // Letting go brings the arm back to rest.
    handTarget = app.handRest;
    app.wasHandMoved = false;
  }
  app.conn.input({
    seq: ++app.inputSeq,
    handTarget,
    handVelocity: null,
    reelRateMS: c.reelRateMS(),
    tug: c.takeTug(),
  });
}

/** Protocol v2: tells the server where the camera looks, at most VIEW_HZ, when it moved. */
function sendView(nowS) {
  if (!app.conn || !app.welcome || !(app.welcome.version >= 2)) return;
  if (nowS - app.lastViewS < 1 / VIEW_HZ) return;
  const cam = app.camera;
  const fovDeg = (cam.fovY * 180) / Math.PI;
  const v = app.lastView;
  const moved = !v || Math.hypot(...cam.eye.map((x, i) => x - v.eye[i])) > 0.05
    || Math.hypot(...cam.target.map((x, i) => x - v.target[i])) > 0.05 || Math.abs(fovDeg - v.fovDeg) > 0.1;
  if (!moved) return;
  app.lastViewS = nowS;
  app.lastView = { eye: cam.eye.slice(), target: cam.target.slice(), fovDeg };
  app.conn.view(app.lastView.eye, app.lastView.target, fovDeg);
  app.viewsSent++;
}

function frame() {
  const nowS = performance.now() / 1000;
  const dtS = Math.min(nowS - app.lastFrameS, 0.25);
  app.lastFrameS = nowS;
  resize();
  const state = app.buffer.sample(nowS);
  const own = state && app.ownKiteId !== null ? state.kites.get(app.ownKiteId) : null;
  const focus = own || (state && state.kites.values().next().value) || null;
  const c = app.controls;
  if (c.cameraSwitches) {
    for (; c.cameraSwitches > 0; c.cameraSwitches--) app.camera.setMode();
    showCameraMode();
  }
  if (c.forceToggles % 2) app.renderer.showForces = !app.renderer.showForces;
  c.forceToggles = 0;
  if (c.zoomSteps) {
    app.camera.zoom(c.zoomSteps);
    c.zoomSteps = 0;
  }
  const wind = app.welcome ? app.welcome.room.wind_m_s : [1, 0, 0];
  const wl = Math.hypot(wind[0], wind[2]) || 1;
  app.camera.update(dtS, focus, state, [wind[0] / wl, 0, wind[2] / wl]);
  app.renderer.draw(app.camera, state, app.kiteInfo, app.ownKiteId, {
    nowS,
    status: app.pilotStatus,
    windSpeed: Math.hypot(...wind),
  });
  showLegend(app.renderer.particles.legend);
  sendInput(nowS, own);
  sendView(nowS);
  adaptResolution();
  app.hud.update(nowS, {
    own,
    wind: app.welcome ? app.welcome.room.wind_m_s : null,
    rttMs: app.conn ? app.conn.rttMs : null,
    bytesReceived: app.conn ? app.conn.bytesReceived : 0,
  });
  requestAnimationFrame(frame);
}

/** Render scale steps: the view drops to a coarser resolution while frames are slow (under
 * 30/s, as with software rendering) and comes back when they are fast; `?scale=1` fixes it. */
const SCALES = [1, 0.75, 0.5];
const fixedScale = Number(params.get('scale')) || null;
let scaleJudgedAt = null;
function adaptResolution() {
  if (fixedScale) {
    app.renderer.setScale(fixedScale);
    return;
  }
  const fps = app.hud.fps;
  if (fps === null || app.hud.windowStartS === scaleJudgedAt) return;
  scaleJudgedAt = app.hud.windowStartS;
  const i = SCALES.indexOf(app.renderer.scale);
  if (fps < 30 && i + 1 < SCALES.length) app.renderer.setScale(SCALES[i + 1]);
  else if (fps > 55 && i > 0) app.renderer.setScale(SCALES[i - 1]);
}

/** The particle colour legend: shown while particles are coloured by speed (SPH rooms). */
let legendShown = '';
function showLegend(ms) {
  const key = ms ? ms.map((v) => v.toFixed(1)).join(' ') : '';
  if (key === legendShown) return;
  legendShown = key;
  $('legend').hidden = !ms;
  if (!ms) return;
  const pct = (f) => `${(f * 100).toFixed(1)}%`;
  $('legend-bar').style.background = `linear-gradient(to right, ${SPEED_RAMP.stops
    .map(([c, f]) => `#${c.getHexString()} ${pct(f)}`).join(', ')})`;
  const ticks = [['legend-slow', ms[0], 0], ['legend-mid', ms[1], SPEED_RAMP.ambientAt], ['legend-fast', ms[2], 1]];
  for (const [id, v, f] of ticks) {
    const el = $(id);
    el.textContent = `${f === 0 ? '≤ ' : f === 1 ? '≥ ' : ''}${v.toFixed(1)}`;
    el.style.left = pct(f);
    el.style.transform = `translateX(${-100 * f}%)`;
  }
}

let keepOutAt = -1;
function resize() {
  const w = app.canvas.clientWidth;
  const h = app.canvas.clientHeight;
  if (app.renderer.width !== w || app.renderer.height !== h) {
    app.renderer.resize(w, h);
    app.camera.resize(w, h);
  }
  // The panels labels keep out of; measured a few times a second (layout is not free).
  const t = performance.now();
  if (t - keepOutAt > 250) {
    keepOutAt = t;
    app.renderer.keepOut = [...document.querySelectorAll('.panel')]
      .filter((el) => !el.hidden)
      .map((el) => {
        const r = el.getBoundingClientRect();
        return { x: r.left, y: r.top, w: r.width, h: r.height };
      })
      .filter((r) => r.w > 0 && r.h > 0);
  }
}

function showCameraMode() {
  $('camera-button').textContent = `camera: ${app.camera.mode}`;
}

$('name').value = params.get('name') || localStorage.getItem('kitefest.name') || '';
$('room').replaceChildren(new Option(params.get('room') || 'festival'));
$('spectate').checked = params.get('role') === 'spectator';
$('join').addEventListener('submit', (e) => {
  e.preventDefault();
  $('room').blur();
  connect();
});
// Picking a room only describes it; the join button joins (once).
$('room').addEventListener('change', describeRoom);
$('rooms-button').addEventListener('click', () => showJoin($('join').hidden));
$('camera-button').addEventListener('click', () => {
  app.controls.cameraSwitches++;
});
$('help-button').addEventListener('click', () => {
  $('help').hidden = !$('help').hidden;
  $('help-button').setAttribute('aria-expanded', String(!$('help').hidden));
});
$('hint-ok').addEventListener('click', () => {
  $('hint').hidden = true;
  localStorage.setItem('kitefest.hinted', '1');
});
if (MODES.includes(params.get('camera'))) app.camera.setMode(params.get('camera'));
showCameraMode();
connect();
requestAnimationFrame(frame);

/**
 * Multisampling unless the page asks otherwise (`?aa=0|1`) or WebGL runs on a software renderer
 * (SwiftShader, llvmpipe: a machine without a GPU, or headless Chromium), where it halves the
 * frame rate: measured in headless Chromium at 1280x800, festival pilot view, 6-8 frames/s with
 * it and 13-14 without.
 */
function wantAntialias(asked) {
  if (asked === '0') return false;
  if (asked === '1') return true;
  try {
    const gl = document.createElement('canvas').getContext('webgl2') || document.createElement('canvas').getContext('webgl');
    const info = gl && gl.getExtension('WEBGL_debug_renderer_info');
    const name = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)) : '';
    gl?.getExtension('WEBGL_lose_context')?.loseContext();
    return !/swiftshader|llvmpipe|software/i.test(name);
  } catch {
    return true;
  }
}
