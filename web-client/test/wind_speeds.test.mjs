// Wind particle speeds: the snapshot message's `wind_speeds` key (docs/protocol.md 6.6) beside
// the payload, decoded from the golden message of protocol/tests/golden_bytes.rs
// (`snapshot_with_wind_speeds`), and the colour ramp the page draws them with.
import assert from 'node:assert/strict';
import { test } from 'node:test';
import { decode } from '@msgpack/msgpack';
import * as THREE from 'three';
import { SnapshotDecoder, WIND_SPEED_STEP_M_S, windSpeeds } from '../src/snapshot_codec.js';
import { SPEED_RAMP, speedColor } from '../src/render.js';

const hex = (s) => Uint8Array.from(s.match(/../g).map((b) => parseInt(b, 16)));
const MESSAGE = hex('87a474797065a8736e617073686f74a47469636b01a8626173656c696e6501a86b65796672616d65c3a961636b5f696e70757400a77061796c6f6164c4100100000280fa01800680fa0120000000ab77696e645f737065656473c402404c');
const RANGES = {
  position_min: [-500, -10, -500], position_max: [500, 490, 500], position_step_m: 1 / 128,
  point_step_m: 1 / 64, orientation_scale: 4096, length_step_m: 0.001, tension_step_n: 0.1,
  line_points: 8, tail_points: 6, particle_step_m: 1 / 32, force_scale: 127,
};

test('the golden snapshot decodes to two particles at 8 and 9.5 m/s', () => {
  const msg = decode(MESSAGE);
  assert.equal(msg.type, 'snapshot');
  const s = new SnapshotDecoder({ ranges: RANGES }).decode(msg);
  assert.deepEqual(s.windParticles, [[0, 2, 0], [0.5, 2, 0]]);
  assert.deepEqual([...s.windSpeeds], [8, 9.5]);
  assert.equal(WIND_SPEED_STEP_M_S, 0.125);
});

test('speeds absent, or not one per particle, are unknown', () => {
  const msg = decode(MESSAGE);
  delete msg.wind_speeds;
  assert.equal(new SnapshotDecoder({ ranges: RANGES }).decode(msg).windSpeeds, null);
  assert.equal(windSpeeds(Uint8Array.of(1, 2, 3), 2), null);
  assert.equal(windSpeeds(Uint8Array.of(255), 1)[0], 31.875);
});

test('the ramp: blue slow, white at the ambient wind, red fast, clamped beyond', () => {
  const c = new THREE.Color();
  const at = (u) => speedColor(u, c).getHex();
  assert.equal(at(SPEED_RAMP.slow), 0x1f5fd0);
  assert.equal(at(0), 0x1f5fd0);
  assert.equal(at(1), 0xf4f4f4);
  assert.equal(at(SPEED_RAMP.fast), 0xd8281c);
  assert.equal(at(10), 0xd8281c);
  // In between the blue fades: red grows from slow to ambient, blue falls from ambient to fast.
  const r = [0.4, 0.6, 0.8].map((u) => speedColor(u, c).r);
  assert.ok(r[0] < r[1] && r[1] < r[2], `red channel ${r}`);
  const b = [1.1, 1.3].map((u) => speedColor(u, c).b);
  assert.ok(b[0] > b[1], `blue channel ${b}`);
  assert.deepEqual(SPEED_RAMP.stops.map(([, f]) => f), [0, SPEED_RAMP.ambientAt, 1]);
});
