// Snapshot payload decoding, written from docs/protocol.md section 6: varint/zigzag words,
// kites full or delta-coded against a baseline tick, then wind particles and sensor forces;
// then the words turned into metres with the room's QuantRanges (section 5).
// Payload version 1 lists every kite; version 2 (protocol 2) lists ids as gaps, keeps the
// baseline's kites it does not list, removes with kind 3, and may send far kites coarse.

/** Payload format versions this decoder reads. */
const PAYLOAD_VERSIONS = [1, 2];
/** Words of a coarse (far) kite: pose, line length, tension, hand, line end. */
const COARSE_WORDS = 15;
/** Decoded baselines kept by tick, as the protocol asks of a client. */
const KEEP_BASELINES = 64;

export class PayloadError extends Error {}

/** Cursor over payload bytes; every read checks the end. */
class Reader {
  constructor(bytes) {
    this.bytes = bytes;
    this.pos = 0;
  }

  u8() {
    if (this.pos >= this.bytes.length) throw new PayloadError(`payload truncated at byte ${this.pos}`);
    return this.bytes[this.pos++];
  }

  /** Unsigned LEB128. Arithmetic, not 32-bit bit operators: values may exceed 2^31. */
  uvarint() {
    let v = 0;
    let scale = 1;
    for (let i = 0; i < 10; i++) {
      const b = this.u8();
      v += (b & 0x7f) * scale;
      if ((b & 0x80) === 0) return v;
      scale *= 128;
    }
    throw new PayloadError(`varint longer than 10 bytes at byte ${this.pos}`);
  }

  /** Zigzag: even u is u/2, odd u is -(u+1)/2. */
  ivarint() {
    const u = this.uvarint();
    return u % 2 === 0 ? u / 2 : -(u + 1) / 2;
  }

  /** A count of items of at least `minBytes` each: a forged count cannot allocate. */
  count(minBytes) {
    const n = this.uvarint();
    if (n > (this.bytes.length - this.pos) / minBytes) {
      throw new PayloadError(`count ${n} at byte ${this.pos} exceeds the payload`);
    }
    return n;
  }
}

/**
 * Decodes the words of a payload: { kites: [{ id, tails, words }], particles: [[w,w,w]],
 * sensors: [[pos words], [dir words]] }, given the baseline's words (or null for a keyframe).
 */
export function decodeWords(bytes, baseline) {
  const r = new Reader(bytes);
  const version = r.u8();
  if (!PAYLOAD_VERSIONS.includes(version)) throw new PayloadError(`payload version ${version}, expected 1 or 2`);
  const v2 = version === 2;
  const flags = r.u8();
  const delta = (flags & 1) !== 0;
  if (delta && !baseline) throw new PayloadError('delta payload without its baseline');
  const base = new Map(delta ? baseline.kites.map((k) => [k.id, k]) : []);

  const kites = [];
  const kept = v2 && delta ? baseline.kites : [];
  let nextKept = 0;
  let prevId = -1;
  const kiteCount = r.count(2);
  for (let i = 0; i < kiteCount; i++) {
    const raw = r.uvarint();
    const id = v2 && prevId >= 0 ? prevId + raw : raw;
    if (id <= prevId) throw new PayloadError(`kite ids not ascending at kite ${id}`);
    prevId = id;
    // Version 2: the baseline's kites before this id that are not listed stay as they were.
    while (nextKept < kept.length && kept[nextKept].id < id) kites.push(kept[nextKept++]);
    if (nextKept < kept.length && kept[nextKept].id === id) nextKept++;
    const kind = r.u8();
    if (v2 && kind === 3) {
      if (!base.has(id)) throw new PayloadError(`kite ${id} removed but not in the baseline`);
      continue;
    }
    if (kind === 0) {
      const tails = r.uvarint();
      const n = r.count(1);
      const words = new Array(n);
      for (let j = 0; j < n; j++) words[j] = r.ivarint();
      kites.push({ id, tails, words });
    } else if (kind === 1 || kind === 2) {
      const b = base.get(id);
      if (!b) throw new PayloadError(`kite ${id} coded against a baseline that lacks it`);
      if (kind === 2) {
        kites.push(b);
        continue;
      }
      const n = b.words.length;
      const mask = [];
      for (let j = 0; j < Math.ceil(n / 8); j++) mask.push(r.u8());
      const words = b.words.slice();
      for (let j = 0; j < n; j++) {
        if (mask[j >> 3] & (1 << (j & 7))) words[j] = b.words[j] + r.ivarint();
      }
      kites.push({ id, tails: b.tails, words });
    } else {
      throw new PayloadError(`kite ${id}: unknown record kind ${kind}`);
    }
  }
  while (nextKept < kept.length) kites.push(kept[nextKept++]);

  const particles = [];
  let prev = [0, 0, 0];
  const particleCount = r.count(3);
  for (let i = 0; i < particleCount; i++) {
    prev = [prev[0] + r.ivarint(), prev[1] + r.ivarint(), prev[2] + r.ivarint()];
    particles.push(prev);
  }
  const sensors = [];
  prev = [0, 0, 0];
  const sensorCount = r.count(6);
  for (let i = 0; i < sensorCount; i++) {
    prev = [prev[0] + r.ivarint(), prev[1] + r.ivarint(), prev[2] + r.ivarint()];
    sensors.push([prev, [r.ivarint(), r.ivarint(), r.ivarint()]]);
  }
  if (r.pos !== bytes.length) throw new PayloadError(`${bytes.length - r.pos} bytes after the sensors`);
  return { kites, particles, sensors };
}

/** Turns words into metres (docs/protocol.md 6.3) with the welcome's `ranges`. */
export function dequantize(q, ranges) {
  const L = ranges.line_points;
  const T = ranges.tail_points;
  const min = ranges.position_min;
  const ps = ranges.position_step_m;
  const pt = ranges.point_step_m;
  const at = (w, i) => [min[0] + w[i] * ps, min[1] + w[i + 1] * ps, min[2] + w[i + 2] * ps];
  const kites = new Map();
  for (const k of q.kites) {
    const w = k.words;
    const expected = 15 + 3 * (L - 2) + 3 * T * k.tails;
    // A coarse kite: straight line from hand to line end, no tail points.
    const coarse = w.length === COARSE_WORDS && expected !== COARSE_WORDS;
    if (w.length !== expected && !coarse) {
      throw new PayloadError(`kite ${k.id}: ${w.length} words, expected ${expected} for ${k.tails} tails`);
    }
    const position = at(w, 0);
    const hand = at(w, 9);
    const end = [0, 1, 2].map((a) => position[a] + w[12 + a] * pt);
    const line = [hand];
    for (let j = 1; j <= L - 2; j++) {
      const o = 15 + 3 * (j - 1);
      line.push([0, 1, 2].map((a) => hand[a] + ((end[a] - hand[a]) * j) / (L - 1) + (coarse ? 0 : w[o + a] * pt)));
    }
    line.push(end);
    const tails = [];
    let o = 15 + 3 * (L - 2);
    for (let t = 0; t < (coarse ? 0 : k.tails); t++) {
      const pts = [];
      let prev = position;
      for (let j = 0; j < T; j++, o += 3) {
        prev = [prev[0] + w[o] * pt, prev[1] + w[o + 1] * pt, prev[2] + w[o + 2] * pt];
        pts.push(prev);
      }
      tails.push(pts);
    }
    kites.set(k.id, {
      id: k.id,
      position,
      orientation: smallestThree(w[3], [w[4], w[5], w[6]], ranges.orientation_scale),
      lineLengthM: w[7] * ranges.length_step_m,
      tensionHandN: w[8] * ranges.tension_step_n,
      hand,
      line,
      tails,
      coarse,
    });
  }
  const pstep = ranges.particle_step_m;
  const particle = (w) => [min[0] + w[0] * pstep, min[1] + w[1] * pstep, min[2] + w[2] * pstep];
  return {
    kites,
    windParticles: q.particles.map(particle),
    sensorForces: q.sensors.map(([p, d]) => [particle(p), d.map((c) => c / ranges.force_scale)]),
  };
}

/** Smallest-three quaternion: the largest component (index i) follows from the other three. */
function smallestThree(index, words, scale) {
  const largest = index >= 0 && index <= 3 ? index : 3;
  const small = words.map((c) => c / scale);
  const rest = Math.sqrt(Math.max(0, 1 - small[0] ** 2 - small[1] ** 2 - small[2] ** 2));
  const q = [];
  let k = 0;
  for (let i = 0; i < 4; i++) q.push(i === largest ? rest : small[k++]);
  const n = Math.hypot(...q) || 1;
  return q.map((c) => c / n);
}

/** Step of a wind particle speed byte (the snapshot's `wind_speeds`, docs/protocol.md 6.6), m/s. */
export const WIND_SPEED_STEP_M_S = 0.125;

/**
 * The snapshot's `wind_speeds` (one byte per particle, beside the payload) in m/s, or null when
 * absent or not one per particle (the speeds are then unknown).
 */
export function windSpeeds(bytes, particles) {
  if (!bytes || bytes.length !== particles || !particles) return null;
  const out = new Float32Array(particles);
  for (let i = 0; i < particles; i++) out[i] = bytes[i] * WIND_SPEED_STEP_M_S;
  return out;
}

/** Per-connection decoder: keeps the recent decoded word states by tick as baselines. */
export class SnapshotDecoder {
  constructor(room) {
    this.ranges = room.ranges;
    /** tick -> words, ascending insertion. */
    this.baselines = new Map();
  }

  /** Decodes a `snapshot` message into a world state in metres; throws if it cannot. */
  decode(msg) {
    const baseline = msg.keyframe ? null : this.baselines.get(msg.baseline);
    if (!msg.keyframe && !baseline) {
      throw new PayloadError(`baseline tick ${msg.baseline} is not held`);
    }
    const words = decodeWords(msg.payload, baseline);
    const state = dequantize(words, this.ranges);
    this.baselines.set(msg.tick, words);
    while (this.baselines.size > KEEP_BASELINES) {
      this.baselines.delete(this.baselines.keys().next().value);
    }
    state.tick = msg.tick;
    state.windSpeeds = windSpeeds(msg.wind_speeds, state.windParticles.length);
    return state;
  }
}
