// The overview camera frames every kite: for festivals of 8 and 200 kites spread over the
// field, each kite's position lies inside the view's frustum (both half-angles), at
// 1280x800 and at a phone's 390x844.
import assert from 'node:assert/strict';
import test from 'node:test';

import { CameraRig } from '../src/camera.js';
import { cross, dot, normalize, sub } from '../src/math.js';

/** Tangents of the angles off the view axis, [horizontal, vertical], of point p. */
function viewAngles(rig, p) {
  const fwd = normalize(sub(rig.target, rig.eye));
  const right = normalize(cross(fwd, [0, 1, 0]));
  const up = cross(right, fwd);
  const d = sub(p, rig.eye);
  const depth = dot(d, fwd);
  assert.ok(depth > 0, `kite at ${p} is behind the overview camera`);
  return [Math.abs(dot(d, right) / depth), Math.abs(dot(d, up) / depth)];
}

function festival(n, seed) {
  let s = seed;
  const rnd = () => ((s = (s * 16807) % 2147483647) / 2147483647);
  const kites = new Map();
  for (let i = 0; i < n; i++) {
    // Pilots along a 200 m row across the wind, kites 10-60 m up and 5-50 m downwind of them.
    const hand = [rnd() * 20, 1.2, -100 + rnd() * 200];
    const position = [hand[0] + 5 + rnd() * 45, 10 + rnd() * 50, hand[2] - 10 + rnd() * 20];
    kites.set(i + 1, { position, hand });
  }
  return { kites };
}

for (const [w, h] of [[1280, 800], [390, 844]]) {
  for (const n of [8, 200]) {
    test(`overview frames all ${n} kites at ${w}x${h}`, () => {
      const rig = new CameraRig();
      rig.resize(w, h);
      rig.setMode('overview');
      const state = festival(n, 42 + n);
      rig.update(0.016, null, state, [1, 0, 0]);
      assert.equal(rig.mode, 'overview');
      const tanY = Math.tan(rig.fovY / 2);
      const tanX = tanY * (w / h);
      for (const k of state.kites.values()) {
        const [ax, ay] = viewAngles(rig, k.position);
        assert.ok(ax <= tanX && ay <= tanY, `kite at ${k.position} outside the frame (${ax} > ${tanX} or ${ay} > ${tanY})`);
      }
    });
  }
}

test('zooming the overview in leaves kites out, so the framing is not trivially wide', () => {
  const rig = new CameraRig();
  rig.resize(1280, 800);
  rig.setMode('overview');
  rig.zoom(8); // 1.25^8 = 6x closer
  const state = festival(200, 7);
  rig.update(0.016, null, state, [1, 0, 0]);
  const tanY = Math.tan(rig.fovY / 2);
  const tanX = tanY * 1.6;
  const out = [...state.kites.values()].filter((k) => {
    const fwd = normalize(sub(rig.target, rig.eye));
    const d = sub(k.position, rig.eye);
    if (dot(d, fwd) <= 0) return true;
    const [ax, ay] = viewAngles(rig, k.position);
    return ax > tanX || ay > tanY;
  });
  assert.ok(out.length > 0);
});
