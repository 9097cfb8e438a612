// Where the view looks from: three cameras, switched with C or the camera button.
// - pilot: a person behind the pilot's hand, looking downwind and up at the own kite (turning
//   slowly, as a head would);
// - follow: behind and a little above one's own kite, upwind of it;
// - overview: far enough upwind and above to frame every kite of the room (a festival of
//   200 kites whole): the bounding sphere of kites and hands fits the narrower field of view.
// The rig only computes eye, target and field of view; render.js turns them into three.js.

import { normalize, sub } from './math.js';

export const MODES = ['pilot', 'follow', 'overview'];
/** The pilot's camera stands this far upwind of the pilot's hand, at a person's eye height, metres. */
const BEHIND_M = 6;
const EYE_HEIGHT_M = 1.7;
/** Field of view limits of the pilot's camera, radians; below ZOOMED_FOV the horizon may leave. */
const MIN_FOV = (12 * Math.PI) / 180;
const MAX_FOV = (80 * Math.PI) / 180;
const ZOOMED_FOV = (50 * Math.PI) / 180;
/** The view of a room with SPH wind: close enough to see particles around the kite. */
export const SPH_FOV = (36 * Math.PI) / 180;
export const DEFAULT_FOV = (70 * Math.PI) / 180;
/** Follow and overview cameras' field of view, radians. */
const WIDE_FOV = (55 * Math.PI) / 180;
/** Follow camera distance behind the kite, metres, and its limits. */
const FOLLOW_M = 9;
const FOLLOW_LIMITS_M = [2.5, 80];
/** Overview: from upwind, above and a little to the side, looking down at the kites. */
const OVERVIEW_DIR = normalize([1, -0.5, 0.35]);
/** Margin of the overview around the kites' bounding sphere (1: touching the frame). */
const OVERVIEW_MARGIN = 1.1;
/** Zoom factor per step (a key press, a wheel notch, a pinch of 25 %). */
const STEP = 1.25;

export class CameraRig {
  constructor() {
    this.mode = 'pilot';
    this.eye = [-BEHIND_M, EYE_HEIGHT_M, 0];
    this.target = [10, 8, 0];
    /** Vertical field of view, radians (the pilot camera's is zoomed; the others are fixed). */
    this.pilotFov = DEFAULT_FOV;
    this.fovY = DEFAULT_FOV;
    this.pitch = 0.45;
    this.yaw = 0;
    this.followM = FOLLOW_M;
    /** Overview distance over the one that frames every kite (zooming changes it). */
    this.overviewScale = 1;
    this.width = 1;
    this.height = 1;
    /** Set to jump to the next view without easing (a new room, a new camera). */
    this.snapNext = true;
  }

  /** Next camera in MODES (or the named one). */
  setMode(mode) {
    this.mode = mode || MODES[(MODES.indexOf(this.mode) + 1) % MODES.length];
    this.snapNext = true;
  }

  resize(width, height) {
    this.width = width;
    this.height = height;
  }

  /** Narrows (steps > 0) or widens the view by factors of 1.25 per step. */
  zoom(steps) {
    if (this.mode === 'pilot') {
      this.pilotFov = clamp(this.pilotFov / STEP ** steps, MIN_FOV, MAX_FOV);
    } else if (this.mode === 'follow') {
      this.followM = clamp(this.followM / STEP ** steps, ...FOLLOW_LIMITS_M);
    } else {
      this.overviewScale = clamp(this.overviewScale / STEP ** steps, 0.15, 4);
    }
  }

  /**
   * @param dtS   seconds since the last frame
   * @param focus the own kite (or the first kite) of the state, or null
   * @param state the interpolated state (for the overview's kites), or null
   * @param windDir horizontal unit vector of the ambient wind
   */
  update(dtS, focus, state, windDir) {
    const k = this.snapNext ? 1 : 1 - Math.exp(-dtS / 0.4);
    let eye;
    let target;
    if (this.mode === 'overview' && state && state.kites.size) {
      [eye, target] = this.overview(state);
      this.fovY = WIDE_FOV;
    } else if (this.mode === 'follow' && focus) {
      const back = windDir;
      const d = this.followM;
      // Nearly level with the kite, so the sail is seen face on against the sky.
      eye = [focus.position[0] - back[0] * d, focus.position[1] + 0.1 * d, focus.position[2] - back[2] * d];
      eye[1] = Math.max(eye[1], 1);
      target = focus.position;
      this.fovY = WIDE_FOV;
    } else if (focus) {
      [eye, target] = this.pilotView(focus, k);
      this.fovY = this.pilotFov;
    } else {
      return;
    }
    this.snapNext = false;
    for (let i = 0; i < 3; i++) {
      this.eye[i] += (eye[i] - this.eye[i]) * k;
      this.target[i] += (target[i] - this.target[i]) * k;
    }
  }

  /** Today's view: behind the pilot at eye height, pitched and turned towards the kite. */
  pilotView(focus, k) {
    const hand = focus.hand;
    const eye = [hand[0] - BEHIND_M, EYE_HEIGHT_M, hand[2]];
    const d = sub(focus.position, eye);
    const horiz = Math.hypot(d[0], d[2]);
    // Aim a little below the kite and keep the horizon on screen (the ground and the pilots
    // give the view its depth), unless that would push the kite out of the top of the view.
    // Zoomed in (a narrow view, as for watching SPH wind) the kite alone matters.
    const fov = this.pilotFov;
    const elevation = Math.atan2(d[1], horiz);
    const horizonPitch = fov / 2 - 0.12;
    const kitePitch = elevation - fov / 2 + 0.18;
    let wantPitch = elevation - 0.12 * fov;
    if (fov >= ZOOMED_FOV) wantPitch = Math.max(Math.min(wantPitch, horizonPitch), kitePitch);
    wantPitch = clamp(wantPitch, 0.05, 1.35);
    const wantYaw = clamp(Math.atan2(d[2], d[0]) * 0.7, -0.9, 0.9);
    this.pitch += (wantPitch - this.pitch) * k;
    this.yaw += (wantYaw - this.yaw) * k;
    const cp = Math.cos(this.pitch);
    const fwd = [cp * Math.cos(this.yaw), Math.sin(this.pitch), cp * Math.sin(this.yaw)];
    // The eye eases in update(); the target is where the eased eye will look.
    return [eye, [eye[0] + fwd[0] * 10, eye[1] + fwd[1] * 10, eye[2] + fwd[2] * 10]];
  }

  /** Eye and target framing every kite and hand of the state. */
  overview(state) {
    const lo = [Infinity, Infinity, Infinity];
    const hi = [-Infinity, -Infinity, -Infinity];
    const grow = (p) => {
      for (let i = 0; i < 3; i++) {
        lo[i] = Math.min(lo[i], p[i]);
        hi[i] = Math.max(hi[i], p[i]);
      }
    };
    for (const kite of state.kites.values()) {
      grow(kite.position);
      grow(kite.hand);
    }
    const c = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2];
    // The farthest kite or hand from the box centre bounds them all; 2 m more for the kites'
    // own size.
    let r2 = 0;
    for (const kite of state.kites.values()) {
      for (const p of [kite.position, kite.hand]) {
        r2 = Math.max(r2, (p[0] - c[0]) ** 2 + (p[1] - c[1]) ** 2 + (p[2] - c[2]) ** 2);
      }
    }
    const r = Math.max(Math.sqrt(r2) + 2, 8);
    const aspect = this.width / this.height;
    const halfY = WIDE_FOV / 2;
    const halfX = Math.atan(Math.tan(halfY) * aspect);
    const dist = (r / Math.sin(Math.min(halfX, halfY))) * OVERVIEW_MARGIN * this.overviewScale;
    const eye = [c[0] - OVERVIEW_DIR[0] * dist, c[1] - OVERVIEW_DIR[1] * dist, c[2] - OVERVIEW_DIR[2] * dist];
    eye[1] = Math.max(eye[1], 2);
    return [eye, c];
  }
}

function clamp(v, lo, hi) {
  return Math.min(Math.max(v, lo), hi);
}
