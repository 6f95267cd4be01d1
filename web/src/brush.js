// The brush panel (tool, radius, strength, detail mode and size, symmetry, invert, dynamic
// topology) and the stroke input: a left drag (mouse, pen or touch) that starts on the
// model sculpts; dabs are SurfacePoints from the page's own raycast, spaced radius/4 apart
// in world units along the drag, with the pen's pressure where the device gives it.
//
// note: SurfacePoint, not Ray dabs: the page already holds and draws the mesh, so its
// raycast puts the dab exactly where the user sees the brush ring, and the session's strand
// does no ray query per dab. The replica may be a tick behind the server; the brush sphere
// selects the server's own faces around the point, so that offset is harmless.

import { TOUCH as THREE_TOUCH } from 'three';
import { pb } from './net.js';

const T = pb.BrushTool;
const D = pb.DetailMode;

export const TOOLS = [
  ['Draw', T.BRUSH_TOOL_DRAW], ['Clay', T.BRUSH_TOOL_CLAY], ['Crease', T.BRUSH_TOOL_CREASE],
  ['Smooth', T.BRUSH_TOOL_SMOOTH], ['Inflate', T.BRUSH_TOOL_INFLATE], ['Flatten', T.BRUSH_TOOL_FLATTEN],
  ['Pinch', T.BRUSH_TOOL_PINCH], ['Grab', T.BRUSH_TOOL_GRAB], ['Snake hook', T.BRUSH_TOOL_SNAKE_HOOK],
];

// detail modes: the unit, the slider's range and default of each
export const DETAIL_MODES = {
  [D.DETAIL_MODE_CONSTANT]: { label: 'Constant (world)', min: 0.001, max: 0.1, value: 0.01, scaled: true },
  [D.DETAIL_MODE_RELATIVE]: { label: 'Relative (pixels)', min: 1, max: 40, value: 6, scaled: false },
  [D.DETAIL_MODE_BRUSH_RELATIVE]: { label: 'Brush relative', min: 0.02, max: 0.5, value: 0.1, scaled: false },
};

const SPACING = 0.25;  // dab spacing, a fraction of the radius
const MAX_DABS_PER_MOVE = 64;
// a finger becomes a stroke once it moved this far or stayed this long alone (a second
// finger before that makes a pinch or an orbit instead)
const TOUCH_SLOP_PX = 8;
const TOUCH_HOLD_MS = 120;
// F + drag: pixels of horizontal motion that scale the radius by e
const RESIZE_PX_PER_E = 150;

export class BrushPanel {
  // onChange(panel): after every change of a control, and once from the constructor
  constructor(root, onChange) {
    this.root = root;
    this.onChange = onChange;
    this.scale = 1;  // world size of the model (Viewer.scale); radius and constant detail scale with it
    const q = (sel) => root.querySelector(sel);
    this.el = {
      tool: q('#tool'), radius: q('#radius'), radiusValue: q('#radius-value'),
      strength: q('#strength'), strengthValue: q('#strength-value'),
      detailMode: q('#detail-mode'), detail: q('#detail'), detailValue: q('#detail-value'),
      mirrorX: q('#mirror-x'), mirrorY: q('#mirror-y'), mirrorZ: q('#mirror-z'),
      invert: q('#invert'), topology: q('#topology'),
    };
    for (const [name, value] of TOOLS) this.el.tool.add(new Option(name, String(value)));
    for (const [value, m] of Object.entries(DETAIL_MODES)) this.el.detailMode.add(new Option(m.label, value));
    this.el.detailMode.value = String(D.DETAIL_MODE_CONSTANT);
    this.el.detailMode.addEventListener('change', () => this.resetDetail());
    root.addEventListener('input', () => this.show());
    this.resetDetail();
  }

  setScale(scale) {
    this.scale = scale;
    this.show();
  }

  resetDetail() {
    const m = DETAIL_MODES[this.el.detailMode.value];
    // note: sliders are 0..1000 on a log scale between the mode's min and max
    this.el.detail.value = String(Math.round(1000 * Math.log(m.value / m.min) / Math.log(m.max / m.min)));
    this.show();
  }

  get radius() {
    const t = Number(this.el.radius.value) / 1000;  // log scale: 0.01 .. 0.6 of the model size
    return this.scale * 0.01 * Math.pow(60, t);
  }

  set radius(r) {
    const t = Math.log(r / (this.scale * 0.01)) / Math.log(60);
    this.el.radius.value = String(Math.round(1000 * Math.min(1, Math.max(0, t))));
    this.show();
  }

  get detailSize() {
    const m = DETAIL_MODES[this.el.detailMode.value];
    const t = Number(this.el.detail.value) / 1000;
    const v = m.min * Math.pow(m.max / m.min, t);
    return m.scaled ? v * this.scale : v;
  }

  get tool() {
    return Number(this.el.tool.value);
  }

  // Grab and Snake Hook follow the cursor: the server refuses invert for them
  get drags() {
    const t = this.tool;
    return t === pb.BrushTool.BRUSH_TOOL_GRAB || t === pb.BrushTool.BRUSH_TOOL_SNAKE_HOOK;
  }

  settings() {
    return {
      tool: this.tool,
      radius: this.radius,
      strength: Number(this.el.strength.value) / 100,
      invert: this.el.invert.checked && !this.drags,
      detailMode: Number(this.el.detailMode.value),
      detailSize: this.detailSize,
      mirrorX: this.el.mirrorX.checked,
      mirrorY: this.el.mirrorY.checked,
      mirrorZ: this.el.mirrorZ.checked,
      topology: this.el.topology.checked,
    };
  }

  show() {
    const fmt = (v) => (v >= 10 ? v.toFixed(0) : v >= 1 ? v.toFixed(1) : v.toPrecision(2));
    this.el.radiusValue.textContent = fmt(this.radius);
    this.el.strengthValue.textContent = (Number(this.el.strength.value) / 100).toFixed(2);
    const mode = Number(this.el.detailMode.value);
    this.el.detailValue.textContent = fmt(this.detailSize) + (mode === D.DETAIL_MODE_RELATIVE ? ' px' : mode === D.DETAIL_MODE_BRUSH_RELATIVE ? ' × r' : '');
    this.el.invert.disabled = this.drags;
    if (this.onChange) this.onChange(this);
  }
}

// Turns pointer drags on the canvas into StrokeBegin, Dab... StrokeEnd, and pointer moves
// into (rate-limited) cursor messages; nothing while the page is read-only (a viewer link).
//
// Mouse and pen: a left drag that starts on the model sculpts at once (Shift held: with the
// Smooth tool; Ctrl held: inverted); one that starts off it goes to the orbit controls. With
// F held a left drag resizes the brush instead (right: larger, left: smaller).
// Touch: one finger on the model sculpts, but only once it has moved TOUCH_SLOP_PX or stayed
// TOUCH_HOLD_MS alone: a second finger in that time makes it a camera gesture (the orbit
// controls see every touch: two fingers pinch to zoom and move to orbit), and a second
// finger during a stroke ends the stroke. One finger off the model orbits.
// While the connection is down (or stalled) a drag on the model sculpts nothing and does
// not turn the camera either: onPaused() says why.
export class Stroker {
  constructor({ viewer, panel, net, onBegin, onDab, onEnd, onPaused }) {
    this.viewer = viewer;
    this.panel = panel;
    this.net = net;        // () => Connection or null (null also while read-only)
    this.onBegin = onBegin;  // (brush): a stroke began with these BrushSettings
    this.onDab = onDab;    // (clientSeq, hit, pressure): a dab was sent (prediction, latency)
    this.onEnd = onEnd;    // (): the stroke ended
    this.onPaused = onPaused || (() => {});  // a drag on the model while disconnected
    this.stroking = null;  // { pointerId, last: Vector3, lastX, lastY, anchor, normal }
    this.resizing = null;  // F + drag: { pointerId, x0, radius0 }
    this.pendingTouch = null;  // a finger on the model, not yet a stroke: { pointerId, x, y, hit, timer }
    this.touches = new Set();  // touch pointers down on the canvas
    this.resizeKey = false;    // F held (main.js)
    this.nextStrokeId = 1;
    this.lastCursorMs = 0;
    this.cursorOff = true;
    this.hover = null;
    this.dabs = 0;         // sent, for the test hook
    this.strokes = 0;      // begun, for the test hook
    this.lastBrush = null; // the settings of the newest stroke begun, for the test hook
    const el = viewer.renderer.domElement;
    // note: a capture listener on the canvas runs before OrbitControls' own (bubble) one,
    // so a mouse drag that starts on the model never reaches the controls
    el.addEventListener('pointerdown', (e) => this.down(e), { capture: true });
    el.addEventListener('pointermove', (e) => this.move(e));
    el.addEventListener('pointerup', (e) => this.up(e));
    el.addEventListener('pointercancel', (e) => this.up(e));
    el.addEventListener('lostpointercapture', (e) => this.up(e));
    el.addEventListener('pointerleave', (e) => { if (e.pointerType !== 'touch') this.leave(); });
    el.addEventListener('contextmenu', (e) => e.preventDefault());
    viewer.controls.touches = { ONE: THREE_TOUCH.ROTATE, TWO: THREE_TOUCH.DOLLY_ROTATE };
  }

  connection() {
    const c = this.net();
    return c && c.connected ? c : null;
  }

  down(e) {
    if (e.pointerType === 'touch') return this.touchDown(e);
    if (this.stroking || this.resizing || e.button !== 0 || e.altKey || e.metaKey) return;
    if (this.resizeKey) return this.startResize(e);
    const hit = this.viewer.pick(e.clientX, e.clientY);
    // note: Shift + drag off the model pans (the controls), on it smooths
    if (!hit) return;  // off the model: the orbit controls rotate
    const net = this.connection();
    if (!net) {
      if (this.net() === null) return;  // read-only: the camera turns
      // note: neither sculpt nor turn the camera behind the person's back: say it is paused
      e.stopImmediatePropagation();
      e.preventDefault();
      this.onPaused();
      return;
    }
    // note: capture phase, before OrbitControls' own listener: it never sees this drag
    e.stopImmediatePropagation();
    e.preventDefault();
    this.viewer.controls.enabled = false;
    this.viewer.renderer.domElement.setPointerCapture(e.pointerId);
    this.begin(net, e, hit, { smooth: e.shiftKey, invert: e.ctrlKey });
  }

  // the stroke from `hit`: StrokeBegin with the panel's brush (Shift: Smooth, Ctrl: inverted)
  begin(net, e, hit, { smooth = false, invert = false } = {}) {
    const brush = this.panel.settings();
    if (smooth) brush.tool = pb.BrushTool.BRUSH_TOOL_SMOOTH;
    if (invert && !isDragTool(brush.tool)) brush.invert = !brush.invert;
    net.send({ event: { begin: { strokeId: this.nextStrokeId++, brush } } });
    this.onBegin(brush);
    this.strokes += 1;
    this.lastBrush = brush;
    this.stroking = {
      pointerId: e.pointerId, radius: brush.radius, tool: brush.tool, touch: e.pointerType === 'touch',
      anchor: hit.point.clone(), normal: hit.normal.clone(), last: null, lastX: e.clientX, lastY: e.clientY,
    };
    this.dab(net, hit, e);
  }

  touchDown(e) {
    this.touches.add(e.pointerId);
    if (this.touches.size > 1) {
      // a second finger: a camera gesture, never a stroke
      this.cancelPendingTouch();
      if (this.stroking && this.stroking.touch) this.up(null);
      this.viewer.controls.enabled = true;
      return;  // the controls see it (and had the first finger): pinch and orbit
    }
    const hit = this.viewer.pick(e.clientX, e.clientY);
    this.viewer.controls.touches.ONE = hit ? null : THREE_TOUCH.ROTATE;
    if (!hit) return;  // one finger off the model orbits
    if (!this.connection()) {
      if (this.net() !== null) this.onPaused();
      return;
    }
    e.preventDefault();
    const pending = { pointerId: e.pointerId, x: e.clientX, y: e.clientY, hit, pointerType: 'touch' };
    pending.timer = setTimeout(() => this.startPendingTouch(pending), TOUCH_HOLD_MS);
    this.pendingTouch = pending;
  }

  startPendingTouch(pending, ev = null) {
    if (this.pendingTouch !== pending) return;
    this.pendingTouch = null;
    clearTimeout(pending.timer);
    const net = this.connection();
    if (!net || this.touches.size !== 1) return;
    this.begin(net, { pointerId: pending.pointerId, clientX: pending.x, clientY: pending.y, pointerType: 'touch' }, pending.hit);
    if (ev) this.dragTo(net, ev);
  }

  cancelPendingTouch() {
    if (!this.pendingTouch) return;
    clearTimeout(this.pendingTouch.timer);
    this.pendingTouch = null;
  }

  startResize(e) {
    e.stopImmediatePropagation();
    e.preventDefault();
    this.viewer.controls.enabled = false;
    this.viewer.renderer.domElement.setPointerCapture(e.pointerId);
    if (!this.hover) this.hover = this.viewer.pick(e.clientX, e.clientY);
    if (this.hover) this.viewer.showRing(this.hover, this.panel.radius);
    this.resizing = { pointerId: e.pointerId, x0: e.clientX, radius0: this.panel.radius };
  }

  // the dab position for the pointer at (x, y): the surface hit, or for Grab and Snake hook
  // the point on the view plane through the grabbed point (they drag it off the surface)
  locate(x, y) {
    const s = this.stroking;
    if (isDragTool(s.tool)) {
      const p = this.viewer.onViewPlane(x, y, s.anchor);
      return p ? { point: p, normal: s.normal } : null;
    }
    return this.viewer.pick(x, y);
  }

  move(e) {
    const r = this.resizing;
    if (r && e.pointerId === r.pointerId) {
      // note: exponential, so a pixel changes the radius by the same ratio at every size
      this.panel.radius = r.radius0 * Math.exp((e.clientX - r.x0) / RESIZE_PX_PER_E);
      this.viewer.resizeRing(this.panel.radius);
      return;
    }
    const pending = this.pendingTouch;
    if (pending && e.pointerId === pending.pointerId) {
      if (Math.hypot(e.clientX - pending.x, e.clientY - pending.y) >= TOUCH_SLOP_PX) this.startPendingTouch(pending, e);
      return;
    }
    const s = this.stroking;
    if (s && e.pointerId === s.pointerId) {
      const net = this.connection();
      if (!net) return this.up(e);
      const samples = typeof e.getCoalescedEvents === 'function' ? e.getCoalescedEvents() : [];
      for (const ev of samples.length ? samples : [e]) this.dragTo(net, ev);
      this.viewer.showRing(this.locate(e.clientX, e.clientY), s.radius);
    } else if (!s && this.touches.size === 0) {
      this.hover = this.viewer.pick(e.clientX, e.clientY);
      this.viewer.showRing(this.hover, this.panel.radius);
    }
    this.cursor(e);
  }

  // the ring again at the same place with the panel's radius ([ and ], F + drag)
  refreshRing() {
    this.viewer.resizeRing(this.stroking ? this.stroking.radius : this.panel.radius);
  }

  // dabs from the previous pointer position to ev's, every radius/4 in world units
  dragTo(net, ev) {
    const s = this.stroking;
    const spacing = s.radius * SPACING;
    const target = this.locate(ev.clientX, ev.clientY);
    if (!target) {
      s.lastX = ev.clientX;
      s.lastY = ev.clientY;
      return;
    }
    const gap = s.last ? s.last.distanceTo(target.point) : Infinity;
    if (gap < spacing) return;
    // a fast drag: fill the gap with dabs at screen points between the two positions
    const n = Math.min(MAX_DABS_PER_MOVE, Number.isFinite(gap) ? Math.floor(gap / spacing) : 1);
    const x0 = s.lastX;
    const y0 = s.lastY;
    for (let i = 1; i <= n; ++i) {
      const t = i / n;
      const hit = i === n ? target : this.locate(x0 + (ev.clientX - x0) * t, y0 + (ev.clientY - y0) * t);
      if (hit && (!s.last || s.last.distanceTo(hit.point) >= spacing * 0.5)) this.dab(net, hit, ev);
    }
    s.lastX = ev.clientX;
    s.lastY = ev.clientY;
  }

  dab(net, hit, ev) {
    const s = this.stroking;
    const seq = net.takeClientSeq();
    const dab = {
      point: { position: vec(hit.point), normal: vec(hit.normal) },
      pixelSizeWorld: this.viewer.pixelSize(hit.point),
      clientSeq: seq,
    };
    if (ev.pointerType === 'pen' && ev.pressure > 0) dab.pressure = ev.pressure;
    net.send({ clientSeq: seq, event: { dab } });
    s.last = hit.point.clone();
    this.dabs += 1;
    this.onDab(seq, hit, dab.pressure);
  }

  // a pointer went up (or was cancelled); null: end the stroke whatever its pointer
  up(e) {
    if (e && e.pointerType === 'touch' && e.type !== 'lostpointercapture') {
      this.touches.delete(e.pointerId);
      const pending = this.pendingTouch;
      // a tap on the model: one dab
      if (pending && pending.pointerId === e.pointerId && e.type === 'pointerup') {
        this.startPendingTouch(pending);
      } else if (pending && pending.pointerId === e.pointerId) {
        this.cancelPendingTouch();
      }
      if (this.touches.size === 0) this.viewer.controls.touches.ONE = THREE_TOUCH.ROTATE;
    }
    const r = this.resizing;
    if (r && (!e || e.pointerId === r.pointerId)) {
      this.resizing = null;
      this.viewer.controls.enabled = true;
      const el = this.viewer.renderer.domElement;
      if (el.hasPointerCapture(r.pointerId)) el.releasePointerCapture(r.pointerId);
      return;
    }
    const s = this.stroking;
    if (!s || (e && e.pointerId !== undefined && e.pointerId !== s.pointerId)) return;
    this.stroking = null;
    this.onEnd();
    if (!s.touch) this.viewer.controls.enabled = true;
    const el = this.viewer.renderer.domElement;
    if (!s.touch && el.hasPointerCapture(s.pointerId)) el.releasePointerCapture(s.pointerId);
    // note: also while stalled: the server must close the stroke, or the next one is refused
    const net = this.net();
    if (net && net.open) net.send({ event: { end: {} } });
  }

  // the cursor others see: at most 20 per second, and one "off the mesh" when it leaves;
  // it carries the brush's radius and tool, for the ring they draw
  cursor(e) {
    const net = this.connection();
    if (!net) return;
    const now = performance.now();
    if (now - this.lastCursorMs < 50) return;
    const hit = this.stroking ? this.locate(e.clientX, e.clientY) : this.hover;
    if (!hit && this.cursorOff) return;
    this.lastCursorMs = now;
    this.cursorOff = !hit;
    const s = this.stroking;
    net.send({
      cursor: hit
        ? { position: vec(hit.point), radius: s ? s.radius : this.panel.radius, tool: s ? s.tool : this.panel.tool }
        : {},
    });
  }

  leave() {
    this.viewer.showRing(null, 0);
    const net = this.connection();
    if (net && !this.cursorOff && !this.stroking) {
      this.cursorOff = true;
      net.send({ cursor: {} });
    }
  }
}

function isDragTool(tool) {
  return tool === pb.BrushTool.BRUSH_TOOL_GRAB || tool === pb.BrushTool.BRUSH_TOOL_SNAKE_HOOK;
}

function vec(v) {
  return { x: v.x, y: v.y, z: v.z };
}
