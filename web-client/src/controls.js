// Pilot controls, by mouse, touch and keyboard:
// - drag (one finger or the mouse) moves the hand; a quick pull down tugs;
// - arrow keys move the hand too (up/down: raise and lower, left/right: across);
// - W/S or the on-screen reel buttons (held) reel the line in and out;
// - space or the tug button: a short pull on the line (the kite climbs for a moment);
// - wheel, pinch or +/-: zoom; C or the camera button: the next camera.

/** Reel speed while a reel key or button is held, m/s. */
export const REEL_RATE_M_S = 3;
/** Hand offset per dragged pixel, metres; the hand stays within HAND_REACH_M of its rest. */
const DRAG_M_PER_PX = 0.01;
export const HAND_REACH_M = 1.5;
/** How far the arrow keys hold the hand from its rest, metres. */
const KEY_HAND_M = 1.0;
/** A downward drag at this speed is a full tug, px/s. */
const FULL_TUG_PX_S = 1500;

export class Controls {
  constructor(canvas) {
    this.keys = new Set();
    /** Hand offset from where the drag started, metres in (x downwind, y up, z across). */
    this.dragOffset = null;
    this.tug = 0;
    /** -1 while the reel-in button is held, +1 for reel-out, 0 otherwise. */
    this.buttonReel = 0;
    /** Zoom steps not yet applied to the camera (+1 narrower/closer, -1 wider/farther). */
    this.zoomSteps = 0;
    /** Camera switches asked for and not yet applied. */
    this.cameraSwitches = 0;
    /** Sensor-force arrows toggled (F). */
    this.forceToggles = 0;

    const pointers = new Map();
    let last = null;
    let pinch = null;
    canvas.addEventListener('pointerdown', (e) => {
      canvas.setPointerCapture(e.pointerId);
      pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
      if (pointers.size === 2) {
        // A second finger: a pinch, not a drag; the hand goes back to rest.
        last = null;
        this.dragOffset = null;
        pinch = spread(pointers);
        return;
      }
      if (pointers.size > 2) return;
      canvas.classList.add('dragging');
      last = { x: e.clientX, y: e.clientY, t: e.timeStamp, x0: e.clientX, y0: e.clientY };
      this.dragOffset = [0, 0, 0];
    });
    canvas.addEventListener('pointermove', (e) => {
      if (!pointers.has(e.pointerId)) return;
      pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
      if (pinch !== null && pointers.size === 2) {
        const d = spread(pointers);
        if (pinch > 0 && d > 0) this.zoomSteps += Math.log(d / pinch) / Math.log(1.25);
        pinch = d;
        return;
      }
      if (!last) return;
      const dx = e.clientX - last.x0;
      const dy = e.clientY - last.y0;
      const c = (v) => Math.max(-HAND_REACH_M, Math.min(HAND_REACH_M, v));
      // Screen right is +z (across); dragging down pulls the hand back upwind (-x) and lower.
      this.dragOffset = [c(-dy * DRAG_M_PER_PX), c(-dy * DRAG_M_PER_PX * 0.3), c(dx * DRAG_M_PER_PX)];
      const dtS = Math.max((e.timeStamp - last.t) / 1000, 1e-3);
      const downPxS = (e.clientY - last.y) / dtS;
      if (downPxS > 0) this.tug = Math.max(this.tug, Math.min(downPxS / FULL_TUG_PX_S, 1));
      last.x = e.clientX;
      last.y = e.clientY;
      last.t = e.timeStamp;
    });
    const end = (e) => {
      pointers.delete(e.pointerId);
      if (pointers.size < 2) pinch = null;
      if (pointers.size === 0) {
        last = null;
        this.dragOffset = null;
        canvas.classList.remove('dragging');
      }
    };
    canvas.addEventListener('pointerup', end);
    canvas.addEventListener('pointercancel', end);
    canvas.addEventListener('wheel', (e) => {
      e.preventDefault();
      if (e.deltaY === 0) return;
      // Scrolling down (towards you) widens the view, as stepping back.
      this.zoomSteps -= Math.sign(e.deltaY) * Math.min(Math.abs(e.deltaY) / 100, 2);
    }, { passive: false });

    window.addEventListener('keydown', (e) => {
      if (e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement) return;
      if (e.key === '+' || e.key === '=') this.zoomSteps++;
      else if (e.key === '-' || e.key === '_') this.zoomSteps--;
      else if (e.code === 'KeyC' && !e.repeat) this.cameraSwitches++;
      else if (e.code === 'KeyF' && !e.repeat) this.forceToggles++;
      if (KEYS.has(e.code)) {
        this.keys.add(e.code);
        // Space and arrows would scroll or press a focused button.
        e.preventDefault();
      }
    });
    window.addEventListener('keyup', (e) => this.keys.delete(e.code));
    window.addEventListener('blur', () => {
      this.keys.clear();
      this.buttonReel = 0;
    });
  }

  /** Binds on-screen buttons: held reel buttons, a tug button (pointer, touch or keyboard). */
  bindButtons({ reelIn, reelOut, tug }) {
    const hold = (el, sign) => {
      const on = (e) => {
        e.preventDefault();
        this.buttonReel = sign;
        el.setPointerCapture?.(e.pointerId);
      };
      const off = () => {
        if (this.buttonReel === sign) this.buttonReel = 0;
      };
      el.addEventListener('pointerdown', on);
      el.addEventListener('pointerup', off);
      el.addEventListener('pointercancel', off);
      el.addEventListener('lostpointercapture', off);
      // Keyboard users: Enter or Space on the focused button holds it like a key.
      el.addEventListener('keydown', (e) => {
        if (e.key === 'Enter' || e.key === ' ') {
          e.preventDefault();
          e.stopPropagation();
          this.buttonReel = sign;
        }
      });
      el.addEventListener('keyup', off);
      el.addEventListener('blur', off);
    };
    hold(reelIn, -1);
    hold(reelOut, 1);
    tug.addEventListener('click', () => {
      this.tug = 1;
    });
  }

  /** Reel rate now, m/s: positive reels out (longer line), negative reels in. */
  reelRateMS() {
    let r = this.buttonReel * REEL_RATE_M_S;
    if (this.keys.has('KeyW')) r -= REEL_RATE_M_S;
    if (this.keys.has('KeyS')) r += REEL_RATE_M_S;
    return Math.max(-REEL_RATE_M_S, Math.min(REEL_RATE_M_S, r));
  }

  /** The hand's offset from its rest now (drag or arrow keys), metres, or null: at rest. */
  handOffset() {
    if (this.dragOffset) return this.dragOffset;
    const k = this.keys;
    const up = (k.has('ArrowUp') ? 1 : 0) - (k.has('ArrowDown') ? 1 : 0);
    const across = (k.has('ArrowRight') ? 1 : 0) - (k.has('ArrowLeft') ? 1 : 0);
    if (!up && !across) return null;
    // Up raises the hand and reaches forward; down pulls it back and low, as a drag does.
    return [up * KEY_HAND_M * 0.8, up * KEY_HAND_M * 0.6, across * KEY_HAND_M];
  }

  /** Tug now, 0..1; a drag or button tug fades out within a fraction of a second. */
  takeTug() {
    const t = this.keys.has('Space') ? 1 : this.tug;
    this.tug *= 0.5;
    if (this.tug < 0.02) this.tug = 0;
    return t;
  }

  /** True while the user is doing anything (then inputs are sent at the full rate). */
  active() {
    return this.handOffset() !== null || this.reelRateMS() !== 0 || this.tug > 0 || this.keys.has('Space');
  }
}

const KEYS = new Set(['KeyW', 'KeyS', 'ArrowUp', 'ArrowDown', 'ArrowLeft', 'ArrowRight', 'Space']);

function spread(pointers) {
  const [a, b] = [...pointers.values()];
  return Math.hypot(a.x - b.x, a.y - b.y);
}
