// Draws one frame with three.js (WebGL) over a sky with horizon and sun that the page paints
// as the canvas' CSS background (SkyBackground): a textured ground with the kites' shadows,
// pilots, lines, twisting tails, shaded double-sided sails, names, and in SPH rooms the wind
// particles coloured by their speeds and the sensor forces (thesis Fig. 7.2).
//
// Per-frame work only writes into buffers made once (or grown when a room needs more):
// every line of the room is one LineSegments, every tail one ribbon mesh, the pilots four
// instanced meshes (near: body, head, arm; far: a plain body), the particles one Points; a
// kite's sail and shadow share one geometry made when the kite appears.

import * as THREE from 'three';

// See Renderer's constructor: colours are used as written, without conversion.
THREE.ColorManagement.enabled = false;

/** Drawn length of a sensor force direction of magnitude 1, metres. */
const SENSOR_FORCE_DRAW_M = 0.5;
/** Tail ribbon width at the kite, metres; it tapers to a third at the end. */
const TAIL_WIDTH_M = 0.09;
/** Turns of a tail's twist per metre along it, and its turning rate, rad/s. */
const TAIL_TWIST_RAD_PER_M = 1.3;
const TAIL_SPIN_RAD_S = 2.5;
/** Line subdivision (Catmull-Rom pieces per span between the line's control points). */
const LINE_PIECES = 4;
/** Labels fade out from this distance to LABEL_GONE_M, metres; one's own never fades. */
const LABEL_FADE_M = 40;
const LABEL_GONE_M = 220;
/** Towards the sun (unit vector): high in the sky, behind the pilot's left shoulder. */
const SUN_DIR = new THREE.Vector3(-0.45, 0.8, -0.4).normalize();
/** Ground size, metres: beyond the overview camera of a large festival. */
const GROUND_M = 30000;
/** Wind particle speed colour scale, in multiples of the ambient wind speed. */
const SPEED_SLOW = 0.3;
const SPEED_FAST = 1.5;
/** The sky overhead: the colour the view is cleared to. */
const SKY_ZENITH = 0x4a74d0;
/** Elevation (degrees) where the sky's gradient reaches SKY_ZENITH. */
const SKY_BAND_TOP_DEG = 40;

export class Renderer {
  /** @param antialias multisampling: crisp edges, at a cost a software renderer feels. */
  constructor(canvas, labelCanvas, { antialias = true } = {}) {
    this.canvas = canvas;
    this.labelCanvas = labelCanvas;
    this.labelCtx = labelCanvas.getContext('2d');
    // Transparent where nothing is drawn: the sky is the canvas' CSS background (SkyBackground).
    this.gl = new THREE.WebGLRenderer({ canvas, antialias, alpha: true, powerPreference: 'high-performance' });
    this.scale = 1;
    this.gl.setPixelRatio(1);
    this.gl.setClearColor(SKY_ZENITH, 0);
    // Colours go to the screen as they are written (hex sRGB in, sRGB out), with no transfer
    // function per pixel. three.js' default converts every fragment from linear to sRGB (a pow
    // per channel): on a software renderer that triples the cost of a pixel (measured in
    // headless Chromium's SwiftShader: a full-screen triangle of 1280x800 took 41-45 ms flat
    // and 140 ms with the sRGB transfer). Lighting is then done on sRGB values, as three.js
    // did before colour management; the view is flat-shaded, and the difference is slight.
    this.gl.outputColorSpace = THREE.LinearSRGBColorSpace;
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(60, 1, 0.1, 40000);
    /** Test switches: draw no kite, or only this kite (the browser test compares screenshots). */
    this.hideKites = false;
    this.onlyKiteId = null;
    /** Sensor-force arrows on or off (F key). */
    this.showForces = true;
    /** Labels drawn in the last frame: {id, text, x, y, w, h, alpha} in CSS pixels. */
    this.labels = [];
    /** Rectangles (CSS pixels) labels keep out of: the HUD and the other panels. */
    this.keepOut = [];
    /** id -> { mesh, shadow, info }. */
    this.kites = new Map();
    /** faces (as JSON) -> KiteShape. */
    this.shapes = new Map();
    this.buildWorld();
  }

  buildWorld() {
    const s = this.scene;
    s.add(new THREE.HemisphereLight(0xeef6ff, 0xb4bfa4, 2.5));
    const sun = new THREE.DirectionalLight(0xfff4dd, 2.6);
    sun.position.copy(SUN_DIR).multiplyScalar(100);
    s.add(sun);
    this.sky = new SkyBackground(this.canvas);
    s.add(makeGround());

    // White: the instance colour is the kite's. A little of it glows by itself, so a sail seen
    // against the light stays its colour (see KiteShape).
    this.sailMaterial = new THREE.MeshLambertMaterial({ color: 0xffffff, side: THREE.DoubleSide });
    this.shadowMaterial = new THREE.MeshBasicMaterial({
      color: 0x1d3313, transparent: true, opacity: 0.35, depthWrite: false,
      side: THREE.DoubleSide, polygonOffset: true, polygonOffsetFactor: -2, polygonOffsetUnits: -2,
    });
    // Planar projection along the sun onto the ground (y = 0.02 m): the kite's own shape.
    const l = SUN_DIR;
    const y0 = 0.02;
    this.shadowProjection = new THREE.Matrix4().set(
      1, -l.x / l.y, 0, (l.x / l.y) * y0,
      0, 0, 0, y0,
      0, -l.z / l.y, 1, (l.z / l.y) * y0,
      0, 0, 0, 1,
    );

    this.lines = new GrowingSegments(new THREE.LineBasicMaterial({ color: 0x1a1a1a, transparent: true, opacity: 0.85 }));
    s.add(this.lines.object);
    this.forces = new GrowingSegments(new THREE.LineBasicMaterial({ color: 0x10b030 }));
    s.add(this.forces.object);
    this.tails = new Ribbons();
    s.add(this.tails.mesh);
    this.pilots = new Pilots(s);
    this.particles = new Particles();
    s.add(this.particles.points);
  }

  /**
   * Keeps `this.kites` (id -> { info, color, shape }) in step with `kiteInfo`; kites of one
   * shape (the same faces) share one instanced sail mesh and one instanced shadow, so a
   * festival of 200 alike kites is two draw calls.
   */
  syncKites(kiteInfo) {
    for (const [id, k] of this.kites) {
      if (kiteInfo.get(id) !== k.info) this.kites.delete(id);
    }
    for (const [id, info] of kiteInfo) {
      if (this.kites.has(id)) continue;
      const faces = info.faces && info.faces.length ? info.faces : DEFAULT_FACES;
      const key = JSON.stringify(faces);
      let shape = this.shapes.get(key);
      if (!shape) {
        shape = new KiteShape(sailGeometry(faces), this.sailMaterial, this.shadowMaterial, this.scene);
        this.shapes.set(key, shape);
      }
      this.kites.set(id, { info, color: new THREE.Color(info.color || '#d03030'), shape });
    }
  }

  /** Render resolution over the page's (1: every CSS pixel; 0.5: a quarter of the pixels,
   * upscaled). A software renderer pays per pixel, so main.js lowers it when frames are slow. */
  setScale(scale) {
    if (scale === this.scale) return;
    this.scale = scale;
    this.gl.setPixelRatio(scale);
    if (this.width) this.gl.setSize(this.width, this.height, false);
  }

  resize(width, height) {
    this.gl.setSize(width, height, false);
    this.camera.aspect = width / height;
    this.camera.updateProjectionMatrix();
    const dpr = window.devicePixelRatio || 1;
    if (this.labelCanvas.width !== Math.round(width * dpr) || this.labelCanvas.height !== Math.round(height * dpr)) {
      this.labelCanvas.width = Math.round(width * dpr);
      this.labelCanvas.height = Math.round(height * dpr);
    }
    this.labelCtx.setTransform(dpr, 0, 0, dpr, 0, 0);
    this.width = width;
    this.height = height;
  }

  /**
   * @param rig      a CameraRig (eye, target, fovY)
   * @param state    interpolated world state, or null
   * @param kiteInfo Map id -> KiteInfo (faces, colour, name) from the welcome and events
   * @param ownKiteId the kite this client flies, or null
   * @param extra    { nowS, status: Map id -> pilot status, windSpeed: the ambient wind's
   *                 speed, m/s (the particles' colour ramp is relative to it) }
   */
  draw(rig, state, kiteInfo, ownKiteId, extra) {
    const cam = this.camera;
    cam.position.set(...rig.eye);
    cam.lookAt(rig.target[0], rig.target[1], rig.target[2]);
    const fovDeg = (rig.fovY * 180) / Math.PI;
    if (Math.abs(cam.fov - fovDeg) > 1e-3) {
      cam.fov = fovDeg;
      cam.updateProjectionMatrix();
    }
    cam.updateMatrixWorld();
    this.sky.update(cam, this.height);
    this.syncKites(kiteInfo);

    const kites = state ? state.kites : new Map();
    for (const shape of this.shapes.values()) shape.begin(kites.size);
    for (const [id, s] of kites) {
      const k = this.kites.get(id);
      if (!k || !this.kiteShown(id)) continue;
      k.shape.add(s.position, s.orientation, k.color, this.shadowProjection);
    }
    for (const shape of this.shapes.values()) shape.end();
    this.drawLines(kites);
    this.drawTails(kites, extra.nowS);
    this.pilots.update(kites, this.kites, ownKiteId, rig.mode === 'pilot', cam.position);
    this.particles.update(state, extra);
    // Sized as PointsMaterial's size attenuation did: half the drawing buffer's height.
    this.particles.material.uniforms.pxScale.value = ((this.height || 800) * this.scale) / 2;
    this.drawForces(state);
    this.gl.render(this.scene, cam);
    this.drawLabels(kites, kiteInfo, ownKiteId, extra.status);
  }

  /** Every line as segments: smoothed through its control points, or one straight segment
   * for a coarse kite (protocol 2's far kites: the line is its chord) - in the 200-kite
   * overview 197 segments where smoothing them gave 5516, which a software renderer pays for. */
  drawLines(kites) {
    const seg = this.lines;
    let n = 0;
    for (const k of kites.values()) n += straightLine(k) ? 1 : (k.line.length - 1) * LINE_PIECES;
    const a = seg.reserve(n);
    let o = 0;
    for (const k of kites.values()) {
      if (!straightLine(k)) {
        o = writeSmoothed(k.line, a, o);
        continue;
      }
      const p = k.line && k.line.length >= 2 ? k.line[0] : k.hand;
      const q = k.line && k.line.length >= 2 ? k.line[k.line.length - 1] : k.position;
      a[o++] = p[0]; a[o++] = p[1]; a[o++] = p[2];
      a[o++] = q[0]; a[o++] = q[1]; a[o++] = q[2];
    }
    seg.commit(n);
  }

  drawTails(kites, nowS) {
    let n = 0;
    for (const [id, k] of kites) {
      if (!this.kiteShown(id)) continue;
      for (const t of k.tails) n += t.length;
    }
    const r = this.tails;
    r.reserve(n);
    let v = 0;
    const spin = nowS * TAIL_SPIN_RAD_S;
    for (const [id, k] of kites) {
      if (!this.kiteShown(id)) continue;
      const kite = this.kites.get(id);
      const color = kite ? kite.color : WHITE;
      k.tails.forEach((tail, ti) => {
        v = r.writeTail(v, k.position, tail, color, spin + ti * 1.7);
      });
    }
    r.commit(v);
  }

  kiteShown(id) {
    return !this.hideKites && (this.onlyKiteId === null || id === this.onlyKiteId);
  }

  drawForces(state) {
    const f = (this.showForces && state && state.sensorForces) || [];
    const a = this.forces.reserve(f.length);
    let o = 0;
    for (const [p, d] of f) {
      a[o++] = p[0]; a[o++] = p[1]; a[o++] = p[2];
      a[o++] = p[0] + d[0] * SENSOR_FORCE_DRAW_M;
      a[o++] = p[1] + d[1] * SENSOR_FORCE_DRAW_M;
      a[o++] = p[2] + d[2] * SENSOR_FORCE_DRAW_M;
    }
    this.forces.commit(f.length);
  }

  /** World point to CSS pixels [x, y, depth m], or null behind the camera or off screen. */
  project(p) {
    const v = TMP.set(p[0], p[1], p[2]).project(this.camera);
    if (v.z < -1 || v.z > 1) return null;
    const depth = TMP2.set(p[0], p[1], p[2]).distanceTo(this.camera.position);
    return [((v.x + 1) / 2) * this.width, ((1 - v.y) / 2) * this.height, depth, v.x, v.y];
  }

  /** Names at their kites, fading with distance, kept out of the HUD and panels. */
  drawLabels(kites, kiteInfo, ownKiteId, status) {
    const ctx = this.labelCtx;
    ctx.clearRect(0, 0, this.width, this.height);
    this.labels.length = 0;
    ctx.textAlign = 'center';
    ctx.textBaseline = 'bottom';
    ctx.lineWidth = 3;
    const placed = [];
    for (const [id, k] of kites) {
      if (!this.kiteShown(id)) continue;
      const own = id === ownKiteId;
      const info = kiteInfo.get(id);
      let text = (info && info.name) || `kite ${id}`;
      const st = status && status.get(id);
      if (st === 'reconnecting') text += ' (reconnecting…)';
      const at = this.project([k.position[0], k.position[1] + 0.9, k.position[2]]);
      if (!at) continue;
      const alpha = own ? 1 : 1 - clamp((at[2] - LABEL_FADE_M) / (LABEL_GONE_M - LABEL_FADE_M), 0, 1);
      if (alpha <= 0.02) continue;
      ctx.font = own ? 'bold 13px system-ui, sans-serif' : '12px system-ui, sans-serif';
      const w = ctx.measureText(text).width + 6;
      const h = 16;
      const box = { x: at[0] - w / 2, y: at[1] - h, w, h };
      // A label under a panel, or over a nearer one, is not drawn: never a wrong name.
      if (this.keepOut.some((r) => overlaps(box, r))) continue;
      if (!own && placed.some((r) => overlaps(box, r))) continue;
      placed.push(box);
      ctx.globalAlpha = alpha;
      ctx.strokeStyle = 'rgba(255,255,255,0.85)';
      ctx.strokeText(text, at[0], at[1]);
      ctx.fillStyle = st === 'reconnecting' ? '#7a4a00' : '#101820';
      ctx.fillText(text, at[0], at[1]);
      this.labels.push({ id, text, x: box.x, y: box.y, w, h, alpha });
    }
    ctx.globalAlpha = 1;
  }
}

const WHITE = new THREE.Color(1, 1, 1);
const TMP = new THREE.Vector3();
const TMP2 = new THREE.Vector3();

/** A diamond 1 m across, for a kite whose shape has not arrived yet. */
const DEFAULT_FACES = [[[0, 0.5, 0], [0, 0, 0.5], [0, -0.5, 0], [0, 0, -0.5]]];

/** The kite's outline polygons (body frame, metres), fan-triangulated, with normals. */
function sailGeometry(faces) {
  const pos = [];
  for (const f of faces) {
    for (let i = 1; i + 1 < f.length; i++) pos.push(...f[0], ...f[i], ...f[i + 1]);
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
  g.computeVertexNormals();
  g.computeBoundingSphere();
  return g;
}

/** The sails of every kite of one shape, and their shadows: two instanced meshes. */
class KiteShape {
  constructor(geometry, sailMaterial, shadowMaterial, scene) {
    this.geometry = geometry;
    this.sailMaterial = sailMaterial;
    this.shadowMaterial = shadowMaterial;
    this.scene = scene;
    this.capacity = 0;
    this.n = 0;
    this.m = new THREE.Matrix4();
    this.ms = new THREE.Matrix4();
    this.q = new THREE.Quaternion();
    this.p = new THREE.Vector3();
  }

  /** Starts a frame with room for `n` kites. */
  begin(n) {
    this.n = 0;
    if (n <= this.capacity) return;
    this.capacity = Math.max(n, this.capacity * 2, 8);
    for (const mesh of [this.sail, this.shadow]) if (mesh) { this.scene.remove(mesh); mesh.dispose(); }
    this.sail = new THREE.InstancedMesh(this.geometry, this.sailMaterial, this.capacity);
    this.shadow = new THREE.InstancedMesh(this.geometry, this.shadowMaterial, this.capacity);
    for (const mesh of [this.sail, this.shadow]) {
      mesh.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
      mesh.frustumCulled = false;
      mesh.count = 0;
      this.scene.add(mesh);
    }
  }

  add(position, orientation, color, shadowProjection) {
    if (!this.sail) return;
    const i = this.n++;
    this.m.compose(this.p.set(position[0], position[1], position[2]),
      this.q.set(orientation[0], orientation[1], orientation[2], orientation[3]), ONE);
    this.sail.setMatrixAt(i, this.m);
    this.sail.setColorAt(i, color);
    this.shadow.setMatrixAt(i, this.ms.multiplyMatrices(shadowProjection, this.m));
  }

  end() {
    if (!this.sail) return;
    this.sail.count = this.shadow.count = this.n;
    this.sail.instanceMatrix.needsUpdate = true;
    this.shadow.instanceMatrix.needsUpdate = true;
    if (this.sail.instanceColor) this.sail.instanceColor.needsUpdate = true;
  }
}

const ONE = new THREE.Vector3(1, 1, 1);

/** Line segments whose vertex buffer grows (doubling) and is otherwise reused. */
class GrowingSegments {
  constructor(material) {
    this.capacity = 0;
    this.geometry = new THREE.BufferGeometry();
    this.object = new THREE.LineSegments(this.geometry, material);
    this.object.frustumCulled = false;
    this.array = new Float32Array(0);
  }

  /** The position array, with room for `n` segments. */
  reserve(n) {
    if (n > this.capacity) {
      this.capacity = Math.max(n, this.capacity * 2, 64);
      this.array = new Float32Array(this.capacity * 6);
      this.attr = new THREE.BufferAttribute(this.array, 3);
      this.attr.setUsage(THREE.DynamicDrawUsage);
      this.geometry.setAttribute('position', this.attr);
    }
    return this.array;
  }

  commit(n) {
    this.geometry.setDrawRange(0, n * 2);
    if (this.attr) {
      this.attr.clearUpdateRanges();
      this.attr.addUpdateRange(0, n * 6);
      this.attr.needsUpdate = true;
    }
  }
}

/** Whether a kite's line is drawn as one straight segment (coarse, or no line points). */
function straightLine(k) {
  return k.coarse || !k.line || k.line.length < 2;
}

/** Catmull-Rom subdivision of a polyline into segment pairs written at a[o..]; returns o. */
function writeSmoothed(pts, a, o) {
  let px = pts[0][0];
  let py = pts[0][1];
  let pz = pts[0][2];
  const last = pts.length - 1;
  for (let i = 0; i < last; i++) {
    const p0 = pts[Math.max(i - 1, 0)];
    const p1 = pts[i];
    const p2 = pts[i + 1];
    const p3 = pts[Math.min(i + 2, last)];
    for (let s = 1; s <= LINE_PIECES; s++) {
      const t = s / LINE_PIECES;
      const t2 = t * t;
      const t3 = t2 * t;
      const c = (j) => 0.5 * (2 * p1[j] + (-p0[j] + p2[j]) * t
        + (2 * p0[j] - 5 * p1[j] + 4 * p2[j] - p3[j]) * t2
        + (-p0[j] + 3 * p1[j] - 3 * p2[j] + p3[j]) * t3);
      const x = c(0);
      const y = c(1);
      const z = c(2);
      a[o++] = px; a[o++] = py; a[o++] = pz;
      a[o++] = x; a[o++] = y; a[o++] = z;
      px = x; py = y; pz = z;
    }
  }
  return o;
}

/** Every tail of the room as one triangle strip set: two vertices per tail point. */
class Ribbons {
  constructor() {
    this.capacity = 0;
    this.geometry = new THREE.BufferGeometry();
    this.mesh = new THREE.Mesh(this.geometry, new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide }));
    this.mesh.frustumCulled = false;
  }

  /** Room for `points` tail points (2 vertices, 2 triangles each). */
  reserve(points) {
    if (points <= this.capacity) return;
    this.capacity = Math.max(points, this.capacity * 2, 256);
    this.pos = new Float32Array(this.capacity * 6);
    this.col = new Float32Array(this.capacity * 6);
    this.index = new Uint32Array(this.capacity * 6);
    this.posAttr = new THREE.BufferAttribute(this.pos, 3).setUsage(THREE.DynamicDrawUsage);
    this.colAttr = new THREE.BufferAttribute(this.col, 3).setUsage(THREE.DynamicDrawUsage);
    this.indexAttr = new THREE.BufferAttribute(this.index, 1).setUsage(THREE.DynamicDrawUsage);
    this.geometry.setAttribute('position', this.posAttr);
    this.geometry.setAttribute('color', this.colAttr);
    this.geometry.setIndex(this.indexAttr);
    this.indices = 0;
  }

  /** Writes one tail from the kite's position along `tail` starting at vertex v; returns v. */
  writeTail(v, root, tail, color, phase) {
    const n = tail.length;
    let prev = root;
    let along = 0;
    const first = v;
    for (let j = 0; j < n; j++) {
      const p = tail[j];
      const next = j + 1 < n ? tail[j + 1] : p;
      let tx = next[0] - prev[0];
      let ty = next[1] - prev[1];
      let tz = next[2] - prev[2];
      const tl = Math.hypot(tx, ty, tz) || 1;
      tx /= tl; ty /= tl; tz /= tl;
      along += Math.hypot(p[0] - prev[0], p[1] - prev[1], p[2] - prev[2]);
      // A side vector across the tail (tangent x up), turned about the tangent by the twist.
      let sx = -tz;
      let sz = tx;
      const sl = Math.hypot(sx, sz) || 1;
      sx /= sl; sz /= sl;
      const th = along * TAIL_TWIST_RAD_PER_M + phase;
      const c = Math.cos(th);
      const s = Math.sin(th);
      // side' = side cos + (t x side) sin
      const cx = ty * sz;
      const cy = tz * sx - tx * sz;
      const cz = -ty * sx;
      const half = (TAIL_WIDTH_M / 2) * (1 - (0.66 * j) / Math.max(n - 1, 1));
      const wx = (sx * c + cx * s) * half;
      const wy = (cy * s) * half;
      const wz = (sz * c + cz * s) * half;
      const o = v * 3;
      this.pos[o] = p[0] - wx; this.pos[o + 1] = p[1] - wy; this.pos[o + 2] = p[2] - wz;
      this.pos[o + 3] = p[0] + wx; this.pos[o + 4] = p[1] + wy; this.pos[o + 5] = p[2] + wz;
      // Shade by how much of its face the ribbon turns to the viewer: the twist shows.
      const shade = 0.55 + 0.45 * Math.abs(c);
      for (let q = 0; q < 6; q += 3) {
        this.col[o + q] = color.r * shade;
        this.col[o + q + 1] = color.g * shade;
        this.col[o + q + 2] = color.b * shade;
      }
      v += 2;
      prev = p;
    }
    for (let j = 0; j + 1 < n; j++) {
      const a = first + 2 * j;
      const i = this.indices;
      this.index[i] = a; this.index[i + 1] = a + 1; this.index[i + 2] = a + 2;
      this.index[i + 3] = a + 1; this.index[i + 4] = a + 3; this.index[i + 5] = a + 2;
      this.indices += 6;
    }
    return v;
  }

  commit(vertices) {
    if (!this.posAttr) return;
    this.geometry.setDrawRange(0, this.indices);
    for (const [attr, n] of [[this.posAttr, vertices * 3], [this.colAttr, vertices * 3], [this.indexAttr, this.indices]]) {
      attr.clearUpdateRanges();
      attr.addUpdateRange(0, n);
      attr.needsUpdate = true;
    }
    this.indices = 0;
  }
}

/** Pilots farther from the camera than this, metres, are drawn as a plain body (Pilots). */
const PILOT_NEAR_M = 60;

/**
 * Pilot figures, instanced: near the camera a body in the kite's colour, a head and an arm to
 * the hand (44 triangles); beyond PILOT_NEAR_M, where a figure is a few pixels tall, only a
 * three-sided body with a flat top (9 triangles). A software renderer (headless Chromium's
 * SwiftShader) pays per triangle: 200 full figures cost 14 ms of the GPU process' time in a
 * frame of the 200-kite overview at render scale 0.5 (`web-client/dev/fps_probe.mjs`, figures
 * hidden: 61 -> 47 ms per frame).
 */
class Pilots {
  constructor(scene) {
    this.capacity = 0;
    this.scene = scene;
    // The body is an open hexagonal cone, the head an icosahedron, the arm a square tube.
    this.bodyGeometry = new THREE.CylinderGeometry(0.17, 0.22, 1.45, 6, 1, true).translate(0, 0.725, 0);
    this.headGeometry = new THREE.IcosahedronGeometry(0.13, 0).translate(0, 1.63, 0);
    // Unit length along +y from the shoulder: scaled to the arm's length and turned to the hand.
    this.armGeometry = new THREE.CylinderGeometry(0.045, 0.045, 1, 6, 1, true).translate(0, 0.5, 0);
    // Far: the figure's height (head included) as a three-sided prism, closed on top.
    this.farGeometry = new THREE.CylinderGeometry(0.17, 0.22, 1.76, 3, 1, false).translate(0, 0.88, 0);
    // Sides and top cap (9 triangles; the bottom stands on the ground, unseen).
    this.farGeometry.setIndex(Array.from(this.farGeometry.index.array.slice(0, 3 * 9)));
    this.farGeometry.clearGroups();
    this.bodyMaterial = new THREE.MeshLambertMaterial({ color: 0xffffff });
    this.skinMaterial = new THREE.MeshLambertMaterial({ color: 0xe0b48f });
    this.m = new THREE.Matrix4();
    this.q = new THREE.Quaternion();
    this.v = new THREE.Vector3();
    this.s = new THREE.Vector3();
    this.c = new THREE.Color();
  }

  grow(n) {
    if (n <= this.capacity) return;
    this.capacity = Math.max(n, this.capacity * 2, 16);
    for (const m of [this.body, this.head, this.arm, this.far]) if (m) { this.scene.remove(m); m.dispose(); }
    this.body = new THREE.InstancedMesh(this.bodyGeometry, this.bodyMaterial, this.capacity);
    this.head = new THREE.InstancedMesh(this.headGeometry, this.skinMaterial, this.capacity);
    this.arm = new THREE.InstancedMesh(this.armGeometry, this.skinMaterial, this.capacity);
    this.far = new THREE.InstancedMesh(this.farGeometry, this.bodyMaterial, this.capacity);
    for (const m of [this.body, this.head, this.arm, this.far]) {
      m.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
      m.frustumCulled = false;
      this.scene.add(m);
    }
  }

  /** `hideOwn`: the pilot's camera stands behind one's own figure, which would fill the view.
   * `eye`: the camera's position (far figures are plain). */
  update(kites, meshes, ownKiteId, hideOwn, eye) {
    this.grow(Math.max(kites.size, 1));
    let i = 0;
    let f = 0;
    const { m, q, v, s, c } = this;
    for (const [id, k] of kites) {
      if (hideOwn && id === ownKiteId) continue;
      const h = k.hand;
      // The pilot stands half a metre upwind of the hand, the shoulder at 1.4 m.
      const fx = h[0] - 0.5;
      const fz = h[2] - 0.15;
      const kite = meshes.get(id);
      c.copy(kite ? kite.color : WHITE);
      if (id !== ownKiteId) c.lerp(GREY, 0.35);
      m.makeTranslation(fx, 0, fz);
      if (Math.hypot(fx - eye.x, eye.y, fz - eye.z) > PILOT_NEAR_M) {
        this.far.setMatrixAt(f, m);
        this.far.setColorAt(f, c);
        f++;
        continue;
      }
      this.body.setMatrixAt(i, m);
      this.head.setMatrixAt(i, m);
      this.body.setColorAt(i, c);
      v.set(h[0] - fx, h[1] - 1.4, h[2] - fz);
      const len = v.length() || 1e-3;
      q.setFromUnitVectors(Y_AXIS, v.divideScalar(len));
      s.set(1, len, 1);
      m.compose(v.set(fx, 1.4, fz), q, s);
      this.arm.setMatrixAt(i, m);
      i++;
    }
    for (const [mesh, n] of [[this.body, i], [this.head, i], [this.arm, i], [this.far, f]]) {
      mesh.count = n;
      mesh.visible = n > 0;
      mesh.instanceMatrix.needsUpdate = true;
      if (mesh.instanceColor) mesh.instanceColor.needsUpdate = true;
    }
  }
}

const GREY = new THREE.Color(0.5, 0.5, 0.5);
const Y_AXIS = new THREE.Vector3(0, 1, 0);

/**
 * Wind particles as points coloured by speed: blue slow, white at the ambient wind, red fast.
 * The speeds are the server's (the snapshot's `wind_speeds`, one per particle): it samples a
 * stride of its particle array, which its neighbour search reorders every step, so the client
 * could not pair particles between snapshots to difference their positions. Without speeds (a
 * server that predates them) every particle has the ambient colour and no legend is shown.
 */
class Particles {
  constructor() {
    this.capacity = 0;
    this.geometry = new THREE.BufferGeometry();
    this.material = pointsMaterial(0.07);
    this.points = new THREE.Points(this.geometry, this.material);
    this.points.frustumCulled = false;
    this.c = new THREE.Color();
    /** The particle array the colours were computed for (a new one each snapshot). */
    this.coloredFor = null;
    /** Whether the last colours are speeds (false: the ambient colour, no speeds sent). */
    this.speedsShown = false;
    /** The ramp in m/s for the legend: [slow (blue), ambient (white), fast (red)], or null. */
    this.legend = null;
  }

  reserve(n) {
    if (n <= this.capacity) return;
    this.capacity = Math.max(n, this.capacity * 2, 1024);
    this.pos = new Float32Array(this.capacity * 3);
    this.col = new Float32Array(this.capacity * 3);
    this.posAttr = new THREE.BufferAttribute(this.pos, 3).setUsage(THREE.DynamicDrawUsage);
    this.colAttr = new THREE.BufferAttribute(this.col, 3).setUsage(THREE.DynamicDrawUsage);
    this.geometry.setAttribute('position', this.posAttr);
    this.geometry.setAttribute('color', this.colAttr);
    this.coloredFor = null;
  }

  update(state, { windSpeed }) {
    const ps = (state && state.windParticles) || [];
    const n = ps.length;
    this.points.visible = n > 0;
    if (!n) {
      this.legend = null;
      return;
    }
    this.reserve(n);
    if (ps === this.coloredFor) return;
    // A new sample (positions and speeds change together, once per snapshot).
    this.coloredFor = ps;
    for (let i = 0, o = 0; i < n; i++, o += 3) {
      const p = ps[i];
      this.pos[o] = p[0]; this.pos[o + 1] = p[1]; this.pos[o + 2] = p[2];
    }
    this.geometry.setDrawRange(0, n);
    this.posAttr.clearUpdateRanges();
    this.posAttr.addUpdateRange(0, n * 3);
    this.posAttr.needsUpdate = true;
    const speeds = state.windSpeeds && state.windSpeeds.length === n ? state.windSpeeds : null;
    const ref = Math.max(windSpeed || 1, 0.5);
    for (let i = 0, o = 0; i < n; i++, o += 3) {
      speedColor(speeds ? speeds[i] / ref : 1, this.c);
      this.col[o] = this.c.r; this.col[o + 1] = this.c.g; this.col[o + 2] = this.c.b;
    }
    this.speedsShown = !!speeds;
    this.legend = speeds ? [SPEED_SLOW * ref, ref, SPEED_FAST * ref] : null;
    this.colAttr.clearUpdateRanges();
    this.colAttr.addUpdateRange(0, n * 3);
    this.colAttr.needsUpdate = true;
  }
}

/**
 * The wind particles' material: a point of size `size` attenuated with depth as three.js'
 * PointsMaterial does (`size * pxScale / depth` pixels, pxScale half the drawing buffer's
 * height; at least one pixel), in its vertex colour, opaque, not written to the depth buffer:
 * PointsMaterial's shader without its unused features (map, alpha test, fog, clipping).
 */
function pointsMaterial(size) {
  return new THREE.ShaderMaterial({
    uniforms: { size: { value: size }, pxScale: { value: 400 } },
    vertexShader: `
      uniform float size;
      uniform float pxScale;
      attribute vec3 color;
      varying vec3 vColor;
      void main() {
        vColor = color;
        vec4 mv = modelViewMatrix * vec4(position, 1.0);
        gl_Position = projectionMatrix * mv;
        gl_PointSize = max(size * pxScale / -mv.z, 1.0);
      }`,
    fragmentShader: `
      varying vec3 vColor;
      void main() {
        gl_FragColor = vec4(vColor, 1.0);
      }`,
    depthWrite: false,
  });
}

const SLOW = new THREE.Color(0x1f5fd0);
const MID = new THREE.Color(0xf4f4f4);
const FAST = new THREE.Color(0xd8281c);

/**
 * The ramp of speedColor for a legend: CSS gradient stops [colour, fraction of the bar] from
 * SPEED_SLOW to SPEED_FAST (multiples of the ambient wind), and where the ambient (1) falls.
 */
export const SPEED_RAMP = {
  slow: SPEED_SLOW,
  fast: SPEED_FAST,
  ambientAt: (1 - SPEED_SLOW) / (SPEED_FAST - SPEED_SLOW),
  stops: [[SLOW, 0], [MID, (1 - SPEED_SLOW) / (SPEED_FAST - SPEED_SLOW)], [FAST, 1]],
};

/** Colour of a speed `u` in multiples of the ambient wind. */
export function speedColor(u, out) {
  if (u <= 1) return out.copy(SLOW).lerp(MID, clamp((u - SPEED_SLOW) / (1 - SPEED_SLOW), 0, 1));
  return out.copy(MID).lerp(FAST, clamp((u - 1) / (SPEED_FAST - 1), 0, 1));
}

/**
 * The sky, painted by the page rather than by WebGL: the canvas is cleared transparent and its
 * CSS background is the gradient from the pale horizon (a little below it, the haze over the
 * far field) to the blue overhead, reached at SKY_BAND_TOP_DEG, with the sun and its glow. A
 * software renderer (headless Chromium's SwiftShader) pays for every pixel it shades: the
 * earlier sky, a band of vertex-coloured triangles around the camera and two sun discs, cost
 * 45 ms of an 80 ms festival frame (`node web-client/dev/fps_probe.mjs --views festival`
 * with the band hidden: 12.5 frames/s with it, 29 without, load average 10), and the same
 * gradient computed per pixel by a shader on one screen-covering triangle cost more still
 * (6.9 frames/s). The browser's compositor paints a CSS
 * gradient for a fraction of that. The stops are placed for the camera's pitch along the view's
 * centre column (exact there; the horizon itself is exact across the view, having no roll).
 */
class SkyBackground {
  constructor(canvas) {
    this.canvas = canvas;
    this.key = '';
    const zenith = new THREE.Color(SKY_ZENITH);
    const horizon = new THREE.Color(0xd2e6f6);
    const below = new THREE.Color(0xa8c0a0);
    const hi = (SKY_BAND_TOP_DEG * Math.PI) / 180;
    const lo = (3 * Math.PI) / 180;
    /** [elevation rad, CSS colour], from the top of the sky down. */
    this.stops = [40, 30, 20, 12, 6, 2, 0, -1, -3].map((deg) => {
      const e = (deg * Math.PI) / 180;
      const c = new THREE.Color();
      if (e >= 0) c.copy(horizon).lerp(zenith, Math.pow(Math.sin(e) / Math.sin(hi), 0.6));
      else c.copy(horizon).lerp(below, Math.min(-e / lo, 1));
      return [e, `#${c.getHexString()}`];
    });
    this.v = new THREE.Vector3();
  }

  /** Places the gradient and the sun for camera `cam` on a view `height` CSS pixels tall. */
  update(cam, height) {
    const f = cam.getWorldDirection(this.v);
    const pitch = Math.asin(clamp(f.y, -1, 1));
    const t = Math.tan((cam.fov * Math.PI) / 360);
    // Screen fraction from the top of the direction at elevation e, on the centre column.
    const at = (e) => (1 - Math.tan(clamp(e - pitch, -1.55, 1.55)) / t) / 2;
    const grad = this.stops.map(([e, c]) => `${c} ${(at(e) * 100).toFixed(1)}%`).join(', ');
    let sun = '';
    const s = this.v.copy(SUN_DIR).add(cam.position).project(cam);
    if (s.z < 1 && Math.abs(s.x) < 1.3 && Math.abs(s.y) < 1.3) {
      // Radii as the discs had: the sun 1.6 degrees, the glow 5.8.
      const px = (deg) => ((Math.tan((deg * Math.PI) / 180) / t) * height) / 2;
      const x = ((s.x + 1) / 2) * 100;
      const y = ((1 - s.y) / 2) * 100;
      sun = `radial-gradient(circle at ${x.toFixed(1)}% ${y.toFixed(1)}%, #ffffff ${px(1.6).toFixed(0)}px, `
        + `rgba(255, 243, 200, 0.25) ${px(1.6).toFixed(0)}px, rgba(255, 243, 200, 0.25) ${px(5.8).toFixed(0)}px, `
        + `rgba(255, 243, 200, 0) ${px(5.8).toFixed(0)}px), `;
    }
    const key = `${sun}linear-gradient(to bottom, ${grad})`;
    if (key === this.key) return;
    this.key = key;
    this.canvas.style.background = key;
  }
}

/** Grass: a 10 m tile of noise with a faint edge (a grid for scale), repeated. */
function makeGround() {
  const size = 128;
  const c = document.createElement('canvas');
  c.width = c.height = size;
  const ctx = c.getContext('2d');
  ctx.fillStyle = '#6f9a4c';
  ctx.fillRect(0, 0, size, size);
  let seed = 7;
  const rnd = () => ((seed = (seed * 16807) % 2147483647) / 2147483647);
  for (let i = 0; i < 1400; i++) {
    const g = 120 + Math.floor(rnd() * 60);
    ctx.fillStyle = `rgba(${g - 50}, ${g}, ${g - 70}, 0.5)`;
    ctx.fillRect(rnd() * size, rnd() * size, 1 + rnd() * 2, 1 + rnd() * 3);
  }
  ctx.fillStyle = 'rgba(40, 70, 30, 0.35)';
  ctx.fillRect(0, 0, size, 1);
  ctx.fillRect(0, 0, 1, size);
  const tex = new THREE.CanvasTexture(c);
  tex.wrapS = tex.wrapT = THREE.RepeatWrapping;
  tex.minFilter = THREE.LinearMipmapNearestFilter;
  const extentM = GROUND_M;
  tex.repeat.set(extentM / 10, extentM / 10);
  // Anisotropic filtering and per-pixel lighting over the whole ground cost a software
  // renderer most of its frame: plain mipmaps, and the light baked into the colour.
  const ground = new THREE.Mesh(
    new THREE.PlaneGeometry(extentM, extentM).rotateX(-Math.PI / 2),
    new THREE.MeshBasicMaterial({ map: tex, color: 0xd8e4c8 }),
  );
  ground.position.set(0, 0, 0);
  return ground;
}

function clamp(v, lo, hi) {
  return Math.min(Math.max(v, lo), hi);
}

function overlaps(a, b) {
  return a.x < b.x + b.w && b.x < a.x + a.w && a.y < b.y + b.h && b.y < a.y + a.h;
}
