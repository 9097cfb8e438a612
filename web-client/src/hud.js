// Heads-up display in words a guest reads at a glance: the kite's height above the ground,
// how much line is out (from the hand to the kite), the pull on the line at the hand, the
// wind at 10 m, ping, frames per second and the bandwidth received.

const $ = (id) => document.getElementById(id);

export class Hud {
  constructor() {
    this.frames = 0;
    this.windowStartS = performance.now() / 1000;
    this.bytesAtWindowStart = 0;
    /** Frames per second over the last full second (also read by the speed measurement). */
    this.fps = null;
    this.kbitS = null;
  }

  update(nowS, { own, wind, rttMs, bytesReceived }) {
    this.frames++;
    const spanS = nowS - this.windowStartS;
    // A new connection counts its bytes from zero.
    if (bytesReceived < this.bytesAtWindowStart) this.bytesAtWindowStart = 0;
    if (spanS >= 1) {
      this.fps = this.frames / spanS;
      this.kbitS = ((bytesReceived - this.bytesAtWindowStart) * 8) / 1000 / spanS;
      this.frames = 0;
      this.windowStartS = nowS;
      this.bytesAtWindowStart = bytesReceived;
    }
    set('hud-height', own ? `${Math.max(own.position[1], 0).toFixed(1)} m` : '–');
    set('hud-line', own ? `${own.lineLengthM.toFixed(1)} m` : '–');
    set('hud-tension', own ? `${own.tensionHandN.toFixed(1)} N` : '–');
    set('hud-wind', wind ? `${Math.hypot(...wind).toFixed(1)} m/s` : '–');
    set('hud-ping', rttMs !== null ? `${rttMs.toFixed(0)} ms` : '–');
    set('hud-fps', this.fps !== null ? `${this.fps.toFixed(0)}` : '–');
    set('hud-kbps', this.kbitS !== null ? `${this.kbitS.toFixed(0)} kbit/s` : '–');
  }
}

function set(id, text) {
  const el = $(id);
  // Writing the same text again would still cost a layout in some browsers.
  if (el.textContent !== text) el.textContent = text;
}
