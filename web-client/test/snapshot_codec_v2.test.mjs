// Payload version 2 (protocol 2): ids as gaps, kites not listed keep their baseline state,
// kind 3 removes, coarse far kites (15 words) decode with a straight line and no tails.
// The bytes are built here by the rules of docs/protocol.md 6.5. Run: node --test web-client/test/
import assert from 'node:assert/strict';
import { test } from 'node:test';
import { PayloadError, SnapshotDecoder, decodeWords } from '../src/snapshot_codec.js';
import { SnapshotBuffer } from '../src/interpolation.js';

const RANGES = {
  position_min: [-500, -10, -500], position_max: [500, 490, 500], position_step_m: 1 / 128,
  point_step_m: 1 / 64, orientation_scale: 4096, length_step_m: 0.001, tension_step_n: 0.1,
  line_points: 8, tail_points: 6, particle_step_m: 1 / 32, force_scale: 127,
};
const uv = (out, v) => { do { let b = v % 128; v = Math.floor(v / 128); out.push(v > 0 ? b | 128 : b); } while (v > 0); };
const iv = (out, v) => uv(out, v >= 0 ? 2 * v : -2 * v - 1);
/** Coarse words of a kite at x metres: position, identity orientation, 20 m, 5 N, hand, end. */
const coarse = (x) => {
  const p = (m, i) => Math.round((m - RANGES.position_min[i]) * 128);
  return [p(x, 0), p(20, 1), p(0, 2), 3, 0, 0, 0, 20000, 50, p(0, 0), p(1, 1), p(0, 2), 0, 0, 0];
};
/** A payload: records [id, kind, words or baseline words] in id order. */
function payload(version, delta, records) {
  const out = [version, delta ? 1 : 0];
  uv(out, records.length);
  let prev = null;
  for (const [id, kind, words, base] of records) {
    uv(out, version === 2 && prev !== null ? id - prev : id);
    prev = id;
    out.push(kind);
    if (kind === 0) {
      uv(out, 2); // two tails, not sent in the coarse form
      uv(out, words.length);
      words.forEach((w) => iv(out, w));
    } else if (kind === 1) {
      const mask = new Array(Math.ceil(words.length / 8)).fill(0);
      const vals = [];
      words.forEach((w, i) => { if (w !== base[i]) { mask[i >> 3] |= 1 << (i & 7); vals.push(w - base[i]); } });
      out.push(...mask);
      vals.forEach((v) => iv(out, v));
    }
  }
  out.push(0, 0); // no particles, no sensors
  return Uint8Array.from(out);
}

test('a v2 keyframe of coarse kites decodes them with straight lines and no tails', () => {
  const d = new SnapshotDecoder({ ranges: RANGES });
  const s = d.decode({ tick: 2, baseline: 2, keyframe: true, payload: payload(2, false, [[5, 0, coarse(10)], [300, 0, coarse(40)]]) });
  assert.deepEqual([...s.kites.keys()], [5, 300]);
  const k = s.kites.get(300);
  assert.ok(Math.abs(k.position[0] - 40) < 0.004);
  assert.equal(k.tails.length, 0);
  assert.equal(k.line.length, 8);
  assert.ok(Math.abs(k.line[3][1] - (1 + (20 - 1) * 3 / 7)) < 0.01, 'the middle point on the chord');
});

test('kites a v2 delta does not list keep their state; kind 3 removes one', () => {
  const d = new SnapshotDecoder({ ranges: RANGES });
  d.decode({ tick: 2, baseline: 2, keyframe: true, payload: payload(2, false, [[1, 0, coarse(1)], [2, 0, coarse(2)], [3, 0, coarse(3)]]) });
  // Tick 4 lists only kite 2 (moved to x = 2.5); kite 1 and 3 are kept.
  const s4 = d.decode({ tick: 4, baseline: 2, keyframe: false, payload: payload(2, true, [[2, 1, coarse(2.5), coarse(2)]]) });
  assert.deepEqual([...s4.kites.keys()], [1, 2, 3]);
  assert.ok(Math.abs(s4.kites.get(1).position[0] - 1) < 0.004, 'kite 1 kept');
  assert.ok(Math.abs(s4.kites.get(2).position[0] - 2.5) < 0.004, 'kite 2 moved');
  // Tick 6 against 4 removes kite 1 and lists nothing else.
  const s6 = d.decode({ tick: 6, baseline: 4, keyframe: false, payload: payload(2, true, [[1, 3]]) });
  assert.deepEqual([...s6.kites.keys()], [2, 3]);
  assert.ok(Math.abs(s6.kites.get(2).position[0] - 2.5) < 0.004, 'kite 2 still at its last state');
  // The interpolation shows a kept kite where it was, not gone.
  const b = new SnapshotBuffer();
  b.reset(60);
  b.push(s4, 4 / 60);
  b.push(s6, 6 / 60);
  const shown = b.sample(6 / 60 + 0.1);
  assert.ok(shown.kites.has(3) && Math.abs(shown.kites.get(3).position[0] - 3) < 0.004);
});

test('a v2 removal of a kite the baseline lacks, and a repeated id, are refused', () => {
  const base = decodeWords(payload(2, false, [[1, 0, coarse(1)]]), null);
  assert.throws(() => decodeWords(payload(2, true, [[7, 3]]), base), PayloadError);
  const repeated = Uint8Array.from([2, 0, 2, 1, 0, 2, 15, ...new Array(15).fill(0), 0, 0, 2, 15, ...new Array(15).fill(0), 0, 0]);
  assert.throws(() => decodeWords(repeated, null), PayloadError);
});
