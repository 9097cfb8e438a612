// Display-rate smoothing: states are shown about 100 ms behind the newest snapshot, between
// the two snapshots around that moment (positions lerp, orientations slerp).

import { lerp, slerp } from './math.js';

/** How far behind the estimated server time the view runs, seconds. */
export const INTERP_DELAY_S = 0.1;
/** Snapshots kept for interpolation (a little over one second at 30 Hz). */
const KEEP = 40;

export class SnapshotBuffer {
  constructor() {
    this.reset(60);
  }

  reset(tickHz) {
    this.tickHz = tickHz;
    /** Decoded world states, ascending by tick. */
    this.states = [];
    /** Smoothed estimate of (server tick - local seconds * tickHz). */
    this.offsetTicks = null;
  }

  /** Adds a decoded state that arrived at local time `nowS`. */
  push(state, nowS) {
    const last = this.states[this.states.length - 1];
    if (last && state.tick <= last.tick) return; // late or duplicate: nothing newer in it
    this.states.push(state);
    if (this.states.length > KEEP) this.states.shift();
    const sample = state.tick - nowS * this.tickHz;
    if (this.offsetTicks === null || Math.abs(sample - this.offsetTicks) > this.tickHz) {
      // First snapshot, or the room restarted/we stalled for a second: jump.
      this.offsetTicks = sample;
    } else {
      // Network jitter averages out; a drifting clock is followed within a few seconds.
      this.offsetTicks += (sample - this.offsetTicks) * 0.05;
    }
  }

  /** A kite reset at `tick` jumps to its launch pose: do not interpolate across the jump. */
  forgetBefore(kiteId, tick) {
    for (const st of this.states) if (st.tick < tick) st.kites.delete(kiteId);
  }

  latest() {
    return this.states[this.states.length - 1] || null;
  }

  /** The interpolated state to draw at local time `nowS`, or null before any snapshot. */
  sample(nowS) {
    const n = this.states.length;
    if (n === 0) return null;
    const renderTick = nowS * this.tickHz + this.offsetTicks - INTERP_DELAY_S * this.tickHz;
    if (n === 1 || renderTick <= this.states[0].tick) return this.states[0];
    for (let i = n - 1; i > 0; i--) {
      const a = this.states[i - 1];
      const b = this.states[i];
      if (renderTick >= a.tick) {
        // Past the newest snapshot (a late packet) hold it rather than extrapolate.
        const t = Math.min((renderTick - a.tick) / (b.tick - a.tick), 1);
        return interpolateStates(a, b, t);
      }
    }
    return this.states[0];
  }
}

/** State between a and b at fraction t in [0, 1]. Kites only in b appear at once. */
export function interpolateStates(a, b, t) {
  const kites = new Map();
  for (const [id, kb] of b.kites) {
    const ka = a.kites.get(id);
    kites.set(id, ka ? interpolateKite(ka, kb, t) : kb);
  }
  return {
    tick: a.tick + (b.tick - a.tick) * t,
    kites,
    // Wind particles are a fresh sample each snapshot, not the same particles: no pairing.
    windParticles: t < 0.5 ? a.windParticles : b.windParticles,
    windSpeeds: t < 0.5 ? a.windSpeeds : b.windSpeeds,
    sensorForces: t < 0.5 ? a.sensorForces : b.sensorForces,
  };
}

function interpolateKite(a, b, t) {
  return {
    ...b,
    position: lerp(a.position, b.position, t),
    orientation: slerp(a.orientation, b.orientation, t),
    hand: lerp(a.hand, b.hand, t),
    lineLengthM: a.lineLengthM + (b.lineLengthM - a.lineLengthM) * t,
    tensionHandN: a.tensionHandN + (b.tensionHandN - a.tensionHandN) * t,
    line: lerpPolyline(a.line, b.line, t),
    tails: b.tails.map((tb, i) => lerpPolyline(a.tails[i], tb, t)),
  };
}

function lerpPolyline(a, b, t) {
  if (!a || a.length !== b.length) return b;
  return b.map((p, i) => lerp(a[i], p, t));
}
