// Local prediction of dabs: each dab the page sends moves the page's own copy of the
// vertices under the brush at once, with the engine's brush and falloff
// (server/engine/ops/sculpt.h), so the surface answers in the frame of the pointer move
// instead of a round trip later. The server's geometry always wins: when a delta comes,
// every chunk the prediction touched is put back to the server's version, and the dabs the
// server has not applied yet (Delta.dabs names the ones it has) are predicted again on top.
// When prediction and server agree, nothing jumps.
//
//   const predictor = new Predictor({ packed, replica, onChange });
//   predictor.begin(brush);                         // StrokeBegin's BrushSettings
//   predictor.dab(clientSeq, { point, normal, pressure });
//   predictor.end();
//   predictor.serverChunk(id, chunk, old);           // the replica took a new chunk version
//   predictor.serverApplied(delta);                  // after the replica applied a delta
//   predictor.reset();                               // a snapshot, a reconnect
//
// What it reproduces (per mirror copy, as the pipeline runs them): Draw, Inflate, Clay,
// Flatten, Smooth, Pinch, Crease, and Grab and Snake Hook as "drag what lies under the
// previous dab" (Grab re-captured at every dab; the engine re-captures every half radius).
// What it does not: refinement and decimation (no topology change locally: on a coarse
// surface the few vertices in the ball move until the server's refined surface comes), the
// engine's fold and crossing guards, Smooth's open-border rule. A seam vertex (in two chunks)
// is one vertex here: its copies are found by position and moved alike.

import { pb } from './net.js';

const T = pb.BrushTool;
const DRAW_DEPTH = 0.1;         // engine kDrawDepth
const NORMAL_REACH = 1.5;       // normals are recomputed within 1.5 radii of the brush
const QUERY_REACH = 2.0;        // chunks whose box is within 2 radii hold every face of those
const LOST_DAB_MS = 5000;       // a dab never echoed (refused) stops being predicted then
const MEASURED_PER_DELTA = 48;  // vertices measure() compares per delta (a stride sample)

function falloff(t) {
  if (t >= 1) return 0;
  if (t <= 0) return 1;
  return 1 - t * t * (3 - 2 * t);
}
const snakeFalloff = (t) => falloff(2 * t - 1);

function normalize(v) {
  const l = Math.hypot(v[0], v[1], v[2]);
  return l > 0 ? [v[0] / l, v[1] / l, v[2] / l] : [0, 0, 0];
}
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const mirrored = (p, mask) => [mask & 1 ? -p[0] : p[0], mask & 2 ? -p[1] : p[1], mask & 4 ? -p[2] : p[2]];

// The chunks of the page's display (packed buffers) as a surface the brush moves.
class DisplaySurface {
  constructor(packed, replica) {
    this.packed = packed;
    this.replica = replica;
    this.touched = new Set();  // chunk ids whose display differs from the server's
  }

  // chunks whose box comes within `reach` of `center`:
  // [{ id, pos, nrm (views, written in place), idx (chunk-local) }]
  query(center, reach) {
    const out = [];
    for (const [id, p] of this.packed.chunks) {
      if (p.box.isEmpty() || boxDistance(p.box, center) > reach) continue;
      const base = this.replica.chunks.get(id);
      if (!base || base.positions.length !== 3 * p.nv) continue;
      out.push({ id, pos: p.positions(), nrm: p.normals(), idx: base.indices });
    }
    return out;
  }

  written(id) {
    this.touched.add(id);
    this.packed.touch(id);
    this.packed.chunks.get(id).updateBox();
  }
}

// Copies of the server's chunks (the measurement's "what the prediction made of them").
class ScratchSurface {
  constructor(chunks) {
    this.chunks = chunks;  // [{ id, pos, nrm, idx, box }]
  }

  query(center, reach) {
    return this.chunks.filter((c) => boxDistance(c.box, center) <= reach);
  }

  written() {}
}

function boxDistance(box, p) {
  const dx = Math.max(box.min.x - p[0], 0, p[0] - box.max.x);
  const dy = Math.max(box.min.y - p[1], 0, p[1] - box.max.y);
  const dz = Math.max(box.min.z - p[2], 0, p[2] - box.max.z);
  return Math.hypot(dx, dy, dz);
}

// One mirror copy of one dab on `surface` (the engine's SculptInput): { tool, c, n, prev,
// hasPrev, r, strength, sign }.
function applyCopy(surface, a) {
  const { tool, r } = a;
  const drags = tool === T.BRUSH_TOOL_GRAB || tool === T.BRUSH_TOOL_SNAKE_HOOK;
  if (drags && !a.hasPrev) return;  // the first dab of a drag captures, moves nothing
  // note: the drags move what lies under the previous dab
  const at = drags ? a.prev : a.c;
  const chunks = surface.query(at, QUERY_REACH * r);
  if (!chunks.length) return;

  // the vertices within NORMAL_REACH radii, one entry per position (seam copies together)
  const keys = new Map();
  // { x, y, z, nx, ny, nz, d (to the brush), inBall, f (falloff, 0 outside the ball), slots: [chunk, i] }
  const verts = [];
  const reach2 = (NORMAL_REACH * r) ** 2;
  const local = chunks.map((ch, k) => {
    const n = ch.pos.length / 3;
    const u = new Int32Array(n).fill(-1);
    for (let i = 0; i < n; ++i) {
      const x = ch.pos[3 * i], y = ch.pos[3 * i + 1], z = ch.pos[3 * i + 2];
      const d2 = (x - at[0]) ** 2 + (y - at[1]) ** 2 + (z - at[2]) ** 2;
      if (d2 >= reach2) continue;
      const key = `${x},${y},${z}`;
      let id = keys.get(key);
      if (id === undefined) {
        id = verts.length;
        keys.set(key, id);
        const d = Math.sqrt(d2);
        verts.push({ x, y, z, nx: ch.nrm[3 * i], ny: ch.nrm[3 * i + 1], nz: ch.nrm[3 * i + 2], d, inBall: d < r, f: d < r ? falloff(d / r) : 0, slots: [] });
      }
      verts[id].slots.push(k, i);
      u[i] = id;
    }
    return u;
  });
  const affected = verts.filter((v) => v.inBall);
  if (!affected.length) return;

  // the falloff-weighted area normal and centre
  const ns = [0, 0, 0];
  const ps = [0, 0, 0];
  let fs = 0;
  for (const v of affected) {
    ns[0] += v.nx * v.f; ns[1] += v.ny * v.f; ns[2] += v.nz * v.f;
    ps[0] += v.x * v.f; ps[1] += v.y * v.f; ps[2] += v.z * v.f;
    fs += v.f;
  }
  let N = normalize(ns);
  if (N[0] === 0 && N[1] === 0 && N[2] === 0) N = normalize(a.n);
  const C = fs > 0 ? [ps[0] / fs, ps[1] / fs, ps[2] / fs] : a.c;
  const s = a.sign;
  const D = DRAW_DEPTH * r;
  const w = (v) => v.f * a.strength;
  const tangentialToCenter = (v, scale) => {
    const x = [a.c[0] - v.x, a.c[1] - v.y, a.c[2] - v.z];
    const k = dot(x, N);
    return [(x[0] - N[0] * k) * scale, (x[1] - N[1] * k) * scale, (x[2] - N[2] * k) * scale];
  };

  // every target from the old positions first (Jacobi, as the engine)
  const moves = [];  // [vert, dx, dy, dz]
  const move = (v, d) => { if (d[0] || d[1] || d[2]) moves.push([v, d[0], d[1], d[2]]); };
  switch (tool) {
    case T.BRUSH_TOOL_DRAW:
      for (const v of affected) move(v, [N[0] * s * D * w(v), N[1] * s * D * w(v), N[2] * s * D * w(v)]);
      break;
    case T.BRUSH_TOOL_INFLATE:
      for (const v of affected) {
        const k = s * D * w(v);
        move(v, [v.nx * k, v.ny * k, v.nz * k]);
      }
      break;
    case T.BRUSH_TOOL_CLAY: {
      const q = [C[0] + N[0] * s * D, C[1] + N[1] * s * D, C[2] + N[2] * s * D];
      for (const v of affected) {
        const h = (v.x - q[0]) * N[0] + (v.y - q[1]) * N[1] + (v.z - q[2]) * N[2];
        if (h * s >= 0) continue;
        move(v, [-N[0] * h * w(v), -N[1] * h * w(v), -N[2] * h * w(v)]);
      }
      break;
    }
    case T.BRUSH_TOOL_FLATTEN:
      for (const v of affected) {
        const h = (v.x - C[0]) * N[0] + (v.y - C[1]) * N[1] + (v.z - C[2]) * N[2];
        const k = -s * h * w(v);
        move(v, [N[0] * k, N[1] * k, N[2] * k]);
      }
      break;
    case T.BRUSH_TOOL_PINCH:
      for (const v of affected) move(v, tangentialToCenter(v, s * 0.5 * w(v)));
      break;
    case T.BRUSH_TOOL_CREASE:
      for (const v of affected) {
        const k = -s * D * w(v) * w(v);
        const t = tangentialToCenter(v, 0.5 * w(v));
        move(v, [N[0] * k + t[0], N[1] * k + t[1], N[2] * k + t[2]]);
      }
      break;
    case T.BRUSH_TOOL_SMOOTH:
      smooth(chunks, local, verts, affected, s, w, move);
      break;
    case T.BRUSH_TOOL_GRAB:
    case T.BRUSH_TOOL_SNAKE_HOOK: {
      const delta = [a.c[0] - a.prev[0], a.c[1] - a.prev[1], a.c[2] - a.prev[2]];
      const hold = Math.min(1, 2 * a.strength);
      const along = tool === T.BRUSH_TOOL_SNAKE_HOOK ? dot(delta, N) : 0;
      const pull = [N[0] * along, N[1] * along, N[2] * along];
      const drag = [delta[0] - pull[0], delta[1] - pull[1], delta[2] - pull[2]];
      for (const v of affected) {
        // Grab: the captured weight f * hold; Snake Hook: pull * hold * its falloff + drag * w
        const kp = hold * snakeFalloff(v.d / r);
        const kd = tool === T.BRUSH_TOOL_GRAB ? v.f * hold : w(v);
        move(v, [pull[0] * kp + drag[0] * kd, pull[1] * kp + drag[1] * kd, pull[2] * kp + drag[2] * kd]);
      }
      break;
    }
    default:
      return;
  }
  if (!moves.length) return;
  for (const [v, dx, dy, dz] of moves) {
    v.x += dx; v.y += dy; v.z += dz;
    for (let j = 0; j < v.slots.length; j += 2) {
      const pos = chunks[v.slots[j]].pos;
      const i = v.slots[j + 1];
      pos[3 * i] = v.x; pos[3 * i + 1] = v.y; pos[3 * i + 2] = v.z;
    }
  }
  refreshNormals(chunks, local, verts);
  for (const ch of chunks) surface.written(ch.id);
}

// Smooth: toward the 1-ring centroid (inverted: away from it along the normal, a quarter
// step), the ring from the triangles of every chunk, seam copies as one vertex.
function smooth(chunks, local, verts, affected, s, w, move) {
  const ring = new Map();  // vert -> Set of neighbour positions ("x,y,z")
  const around = (v) => {
    let set = ring.get(v);
    if (!set) ring.set(v, (set = new Set()));
    return set;
  };
  chunks.forEach((ch, k) => {
    const u = local[k];
    const ix = ch.idx;
    for (let t = 0; t < ix.length; t += 3) {
      for (let e = 0; e < 3; ++e) {
        const id = u[ix[t + e]];
        if (id < 0 || !verts[id].inBall) continue;
        const set = around(verts[id]);
        for (const o of [ix[t + ((e + 1) % 3)], ix[t + ((e + 2) % 3)]]) {
          set.add(`${ch.pos[3 * o]},${ch.pos[3 * o + 1]},${ch.pos[3 * o + 2]}`);
        }
      }
    }
  });
  for (const v of affected) {
    const set = ring.get(v);
    if (!set || !set.size) continue;
    let sx = 0, sy = 0, sz = 0;
    for (const key of set) {
      const [x, y, z] = key.split(',').map(Number);
      sx += x; sy += y; sz += z;
    }
    const n = set.size;
    const toward = [sx / n - v.x, sy / n - v.y, sz / n - v.z];
    const k = Math.min(1, Math.max(0, w(v)));
    if (s > 0) {
      move(v, [toward[0] * k, toward[1] * k, toward[2] * k]);
    } else {
      const nn = [v.nx, v.ny, v.nz];
      const m = -0.25 * k * dot(toward, nn);
      move(v, [nn[0] * m, nn[1] * m, nn[2] * m]);
    }
  }
}

// The normals of every vertex near the brush, as the engine computes them: the sum of its
// faces' cross products (area-weighted), normalized.
function refreshNormals(chunks, local, verts) {
  const sum = new Float64Array(3 * verts.length);
  chunks.forEach((ch, k) => {
    const u = local[k];
    const ix = ch.idx;
    const p = ch.pos;
    for (let t = 0; t < ix.length; t += 3) {
      const a = ix[t], b = ix[t + 1], c = ix[t + 2];
      if (u[a] < 0 && u[b] < 0 && u[c] < 0) continue;
      const e1x = p[3 * b] - p[3 * a], e1y = p[3 * b + 1] - p[3 * a + 1], e1z = p[3 * b + 2] - p[3 * a + 2];
      const e2x = p[3 * c] - p[3 * a], e2y = p[3 * c + 1] - p[3 * a + 1], e2z = p[3 * c + 2] - p[3 * a + 2];
      const nx = e1y * e2z - e1z * e2y, ny = e1z * e2x - e1x * e2z, nz = e1x * e2y - e1y * e2x;
      for (const q of [a, b, c]) {
        const id = u[q];
        if (id < 0) continue;
        sum[3 * id] += nx; sum[3 * id + 1] += ny; sum[3 * id + 2] += nz;
      }
    }
  });
  verts.forEach((v, id) => {
    const l = Math.hypot(sum[3 * id], sum[3 * id + 1], sum[3 * id + 2]);
    if (!(l > 0)) return;
    const nx = sum[3 * id] / l, ny = sum[3 * id + 1] / l, nz = sum[3 * id + 2] / l;
    for (let j = 0; j < v.slots.length; j += 2) {
      const nrm = chunks[v.slots[j]].nrm;
      const i = v.slots[j + 1];
      nrm[3 * i] = nx; nrm[3 * i + 1] = ny; nrm[3 * i + 2] = nz;
    }
  });
}

export class Predictor {
  constructor({ packed, replica, onChange }) {
    this.display = new DisplaySurface(packed, replica);
    this.replica = replica;
    this.onChange = onChange;  // () => void: the display changed (redraw)
    this.enabled = true;
    this.stroke = null;        // { brush, prev: [8 copies], dabs }
    this.pending = [];         // dabs sent, not in the server's geometry yet, oldest first
    this.measuring = false;    // compare predictions with the server's result (startMeasuring())
    this.measured = null;
    this.oldChunks = new Map();  // while measuring: id -> the server chunk a delta replaced
    this.predictMs = 0;          // of the newest dab
  }

  begin(brush) {
    this.stroke = { brush, prev: new Array(8).fill(null), dabs: 0 };
  }

  end() {
    this.stroke = null;
  }

  // Dab number `seq` of the current stroke at `point` (THREE.Vector3) with `normal`.
  dab(seq, { point, normal, pressure }) {
    const st = this.stroke;
    if (!st || !this.enabled) return;
    const b = st.brush;
    const t0 = performance.now();
    const center = [point.x, point.y, point.z];
    const nrm = normalize([normal.x, normal.y, normal.z]);
    const copies = [];
    for (let mask = 0; mask < 8; ++mask) {
      if ((mask & 1 && !b.mirrorX) || (mask & 2 && !b.mirrorY) || (mask & 4 && !b.mirrorZ)) continue;
      const c = mirrored(center, mask);
      copies.push({
        tool: b.tool, c, n: mirrored(nrm, mask), prev: st.prev[mask] || c, hasPrev: st.dabs > 0,
        r: b.radius, strength: b.strength * (pressure ?? 1), sign: b.invert ? -1 : 1,
      });
      st.prev[mask] = c;
    }
    st.dabs += 1;
    const record = { seq, copies, sent: performance.now() };
    this.pending.push(record);
    for (const a of record.copies) applyCopy(this.display, a);
    this.predictMs = performance.now() - t0;
    this.onChange();
  }

  // The replica replaced chunk `id` (`old`: its previous version, or undefined).
  serverChunk(id, chunk, old) {
    if (this.measuring && old && !this.oldChunks.has(id)) this.oldChunks.set(id, old);
  }

  // After a delta: the server's geometry for every chunk the prediction touched, then the
  // dabs it does not include yet predicted again on top.
  serverApplied(delta) {
    let applied = 0;
    for (const d of delta.dabs) applied = Math.max(applied, Number(d));
    const now = performance.now();
    const done = this.pending.filter((p) => p.seq <= applied);
    if (this.measuring && done.length) this.measure(done);
    this.oldChunks.clear();
    this.pending = this.pending.filter((p) => p.seq > applied && now - p.sent < LOST_DAB_MS);
    this.restore();
    for (const p of this.pending) for (const a of p.copies) applyCopy(this.display, a);
    this.onChange();
  }

  // puts every touched chunk back to the server's geometry
  restore() {
    const { packed } = this.display;
    for (const id of this.display.touched) {
      const p = packed.chunks.get(id);
      const base = this.replica.chunks.get(id);
      if (!p || !base || base.positions.length !== 3 * p.nv) continue;
      p.positions().set(base.positions);
      p.normals().set(base.normals);
      packed.touch(id);
      p.updateBox();
    }
    this.display.touched.clear();
  }

  // A snapshot or a reconnect: nothing pending any more (a stroke does not survive a reconnect).
  reset() {
    this.pending = [];
    this.stroke = null;
    this.restore();
    this.oldChunks.clear();
    this.onChange();
  }

  // The dabs `done` predicted on the server's geometry before this delta, against the
  // server's geometry after it: for every vertex the prediction moved, its distance to the
  // server's new surface, and the same for where it was before (the jump without prediction).
  measure(done) {
    // only the chunks near the dabs (their boxes within reach of a brush centre)
    const balls = done.flatMap((p) => p.copies.flatMap((a) => [[a.c, a.r], [a.prev, a.r]]));
    const near = (box) => balls.some(([c, r]) => boxDistance(box, c) <= QUERY_REACH * r);
    const scratch = [];
    const ids = new Set([...this.replica.chunks.keys(), ...this.oldChunks.keys()]);
    for (const id of ids) {
      const c = this.oldChunks.get(id) || this.replica.chunks.get(id);
      if (!c) continue;
      const box = boxOf(c.positions);
      if (near(box)) scratch.push({ id, pos: c.positions.slice(), nrm: c.normals.slice(), idx: c.indices, orig: c.positions, box });
    }
    const surface = new ScratchSurface(scratch);
    for (const p of done) for (const a of p.copies) applyCopy(surface, a);
    const m = this.measured;
    m.dabs += done.length;
    const target = [...this.replica.chunks.values()]
      .map((c) => ({ pos: c.positions, idx: c.indices, box: boxOf(c.positions) }))
      .filter((c) => near(c.box));
    const moves = [];
    for (const ch of scratch) {
      for (let i = 0; i < ch.pos.length; i += 3) {
        if (ch.pos[i] !== ch.orig[i] || ch.pos[i + 1] !== ch.orig[i + 1] || ch.pos[i + 2] !== ch.orig[i + 2]) moves.push([ch, i]);
      }
    }
    // note: a sample: the nearest-triangle search is brute force over the chunks near by
    const stride = Math.max(1, Math.floor(moves.length / MEASURED_PER_DELTA));
    for (let k = 0; k < moves.length; k += stride) {
      const [ch, i] = moves[k];
      const moved = Math.hypot(ch.pos[i] - ch.orig[i], ch.pos[i + 1] - ch.orig[i + 1], ch.pos[i + 2] - ch.orig[i + 2]);
      const e = distanceToSurface(target, ch.pos[i], ch.pos[i + 1], ch.pos[i + 2]);
      const e0 = distanceToSurface(target, ch.orig[i], ch.orig[i + 1], ch.orig[i + 2]);
      m.vertices += 1;
      m.sum += e;
      m.max = Math.max(m.max, e);
      m.sumUnpredicted += e0;
      m.maxUnpredicted = Math.max(m.maxUnpredicted, e0);
      m.moved += moved;
    }
  }

  // Compares every prediction with the server's result from now on (a test's figures).
  startMeasuring() {
    this.measuring = true;
    this.measured = { dabs: 0, vertices: 0, sum: 0, max: 0, sumUnpredicted: 0, maxUnpredicted: 0, moved: 0 };
  }

  // the figures measure() gathered since startMeasuring(): mean and max distances (world
  // units) of the sampled moved vertices to the server's surface, predicted and not
  report() {
    const m = this.measured;
    const n = Math.max(1, m.vertices);
    return {
      dabs: m.dabs, vertices: m.vertices, meanMoved: m.moved / n,
      mean: m.sum / n, max: m.max, meanUnpredicted: m.sumUnpredicted / n, maxUnpredicted: m.maxUnpredicted,
    };
  }
}

function boxOf(pos) {
  const min = { x: Infinity, y: Infinity, z: Infinity };
  const max = { x: -Infinity, y: -Infinity, z: -Infinity };
  for (let i = 0; i < pos.length; i += 3) {
    min.x = Math.min(min.x, pos[i]); max.x = Math.max(max.x, pos[i]);
    min.y = Math.min(min.y, pos[i + 1]); max.y = Math.max(max.y, pos[i + 1]);
    min.z = Math.min(min.z, pos[i + 2]); max.z = Math.max(max.z, pos[i + 2]);
  }
  return { min, max };
}

// distance from (x, y, z) to the nearest triangle of `chunks` (searched by box distance)
function distanceToSurface(chunks, x, y, z) {
  let best = Infinity;
  const p = [x, y, z];
  for (const ch of chunks) {
    if (boxDistance(ch.box, p) >= best) continue;
    const pos = ch.pos;
    const ix = ch.idx;
    for (let t = 0; t < ix.length; t += 3) {
      const d = pointTriangle(p, pos, ix[t], ix[t + 1], ix[t + 2]);
      if (d < best) best = d;
    }
  }
  return best;
}

// Ericson, Real-Time Collision Detection 5.1.5: closest point on a triangle, its distance.
function pointTriangle(p, pos, ia, ib, ic) {
  const a = [pos[3 * ia], pos[3 * ia + 1], pos[3 * ia + 2]];
  const b = [pos[3 * ib], pos[3 * ib + 1], pos[3 * ib + 2]];
  const c = [pos[3 * ic], pos[3 * ic + 1], pos[3 * ic + 2]];
  const sub = (u, v) => [u[0] - v[0], u[1] - v[1], u[2] - v[2]];
  const ab = sub(b, a), ac = sub(c, a), ap = sub(p, a);
  const dist = (q) => Math.hypot(p[0] - q[0], p[1] - q[1], p[2] - q[2]);
  const d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return dist(a);
  const bp = sub(p, b);
  const d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return dist(b);
  const vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const v = d1 / (d1 - d3);
    return dist([a[0] + ab[0] * v, a[1] + ab[1] * v, a[2] + ab[2] * v]);
  }
  const cp = sub(p, c);
  const d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return dist(c);
  const vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const w = d2 / (d2 - d6);
    return dist([a[0] + ac[0] * w, a[1] + ac[1] * w, a[2] + ac[2] * w]);
  }
  const va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
    const w = (d4 - d3) / (d4 - d3 + (d5 - d6));
    return dist([b[0] + (c[0] - b[0]) * w, b[1] + (c[1] - b[1]) * w, b[2] + (c[2] - b[2]) * w]);
  }
  const denom = 1 / (va + vb + vc);
  const v = vb * denom, w = vc * denom;
  return dist([a[0] + ab[0] * v + ac[0] * w, a[1] + ab[1] * v + ac[1] * w, a[2] + ab[2] * v + ac[2] * w]);
}
