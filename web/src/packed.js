// Every chunk of the session drawn from a few large buffers ("slabs"): each slab is one
// position, one normal and one index buffer (plus a line index for the wireframe) drawn by
// one THREE.Mesh, so a session of 2,048 chunks is one or two draw calls instead of 2,048.
// A chunk owns a range of a slab's vertices and a range of its triangles (first fit from a
// free list, freed ranges merged); a new version of a chunk is written in place of the old
// one when it fits and uploaded as that range only (BufferAttribute.addUpdateRange).
//
//   const packed = new PackedMesh({ group, wireGroup, material, wireMaterial });
//   packed.reserve(vertices, triangles);               // room for a snapshot, before its chunks
//   packed.set(id, { positions, normals, indices });   // Float32Array xyz, Uint32Array (chunk-local)
//   packed.remove(id);
//   packed.raycast(ray) -> { point, normal, distance, chunkId } | null
//   const c = packed.chunks.get(id);  c.positions(), c.normals()  (views into the slab, for
//   in-place edits: then packed.touch(id))
//   packed.dispose();
//
// note: a freed triangle range is filled with (0, 0, 0): degenerate triangles that draw
// nothing, so holes need no separate draw ranges; a slab draws up to its highest used
// triangle. Holes are reused by later allocations; nothing is compacted.

import * as THREE from 'three';

const FIRST_VERTICES = 1 << 16;
const MAX_VERTICES = 1 << 21;   // a slab: at most 2 M vertices (24 MiB of positions)
const MAX_TRIANGLES = 1 << 22;  // and 4 M triangles (48 MiB of indices)

// First-fit ranges of [0, capacity): allocate(n) -> start or -1; free(start, n).
class Ranges {
  constructor(capacity) {
    this.capacity = capacity;
    this.free = [[0, capacity]];  // [start, length], ascending, never adjacent
    this.used = 0;
  }

  allocate(n) {
    if (n === 0) return 0;
    for (let i = 0; i < this.free.length; ++i) {
      const r = this.free[i];
      if (r[1] < n) continue;
      const start = r[0];
      r[0] += n;
      r[1] -= n;
      if (r[1] === 0) this.free.splice(i, 1);
      this.used += n;
      return start;
    }
    return -1;
  }

  release(start, n) {
    if (n === 0) return;
    this.used -= n;
    let i = 0;
    while (i < this.free.length && this.free[i][0] < start) i += 1;
    this.free.splice(i, 0, [start, n]);
    // merge with the next, then the previous
    if (i + 1 < this.free.length && start + n === this.free[i + 1][0]) {
      this.free[i][1] += this.free[i + 1][1];
      this.free.splice(i + 1, 1);
    }
    if (i > 0 && this.free[i - 1][0] + this.free[i - 1][1] === start) {
      this.free[i - 1][1] += this.free[i][1];
      this.free.splice(i, 1);
    }
  }

  // one past the highest used element
  end() {
    const last = this.free[this.free.length - 1];
    return last && last[0] + last[1] === this.capacity ? last[0] : this.capacity;
  }

  grow(capacity) {
    const last = this.free[this.free.length - 1];
    if (last && last[0] + last[1] === this.capacity) last[1] += capacity - this.capacity;
    else this.free.push([this.capacity, capacity - this.capacity]);
    this.capacity = capacity;
  }
}

class Slab {
  constructor(owner, vertices, triangles) {
    this.owner = owner;
    this.vertices = new Ranges(vertices);
    this.triangles = new Ranges(triangles);
    this.position = new Float32Array(3 * vertices);
    this.normal = new Float32Array(3 * vertices);
    this.index = new Uint32Array(3 * triangles);
    this.lines = null;  // 6 per triangle, made when the wireframe is first shown
    this.build();
  }

  build() {
    const usage = THREE.DynamicDrawUsage;
    const geometry = new THREE.BufferGeometry();
    this.positionAttr = new THREE.BufferAttribute(this.position, 3).setUsage(usage);
    this.normalAttr = new THREE.BufferAttribute(this.normal, 3).setUsage(usage);
    this.indexAttr = new THREE.BufferAttribute(this.index, 1).setUsage(usage);
    geometry.setAttribute('position', this.positionAttr);
    geometry.setAttribute('normal', this.normalAttr);
    geometry.setIndex(this.indexAttr);
    // note: never culled or raycast by three.js (PackedMesh.raycast does it per chunk)
    geometry.boundingSphere = new THREE.Sphere(new THREE.Vector3(), Infinity);
    const mesh = new THREE.Mesh(geometry, this.owner.material);
    mesh.frustumCulled = false;
    mesh.raycast = () => {};
    this.geometry = geometry;
    this.mesh = mesh;
    this.owner.group.add(mesh);
    if (this.lines) this.buildLines();
    this.drawn();
  }

  buildLines() {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', this.positionAttr);
    this.linesAttr = new THREE.BufferAttribute(this.lines, 1).setUsage(THREE.DynamicDrawUsage);
    geometry.setIndex(this.linesAttr);
    geometry.boundingSphere = new THREE.Sphere(new THREE.Vector3(), Infinity);
    const wire = new THREE.LineSegments(geometry, this.owner.wireMaterial);
    wire.frustumCulled = false;
    wire.raycast = () => {};
    this.lineGeometry = geometry;
    this.wire = wire;
    this.owner.wireGroup.add(wire);
  }

  showLines() {
    if (this.lines) return;
    this.lines = new Uint32Array(6 * this.triangles.capacity);
    this.writeLines(0, this.triangles.end());
    this.buildLines();
    this.drawn();
  }

  writeLines(t0, n) {
    const ix = this.index;
    const ln = this.lines;
    for (let t = t0; t < t0 + n; ++t) {
      const a = ix[3 * t];
      const b = ix[3 * t + 1];
      const c = ix[3 * t + 2];
      const o = 6 * t;
      ln[o] = a; ln[o + 1] = b; ln[o + 2] = b; ln[o + 3] = c; ln[o + 4] = c; ln[o + 5] = a;
    }
    if (this.linesAttr) {
      this.linesAttr.addUpdateRange(6 * t0, 6 * n);
      this.linesAttr.needsUpdate = true;
    }
  }

  // the draw ranges: up to the highest used triangle
  drawn() {
    const end = this.triangles.end();
    this.geometry.setDrawRange(0, 3 * end);
    if (this.lineGeometry) this.lineGeometry.setDrawRange(0, 6 * end);
  }

  // Doubles what is short (up to the maximum): new, larger buffers with the old contents,
  // uploaded whole once. False when the slab is at its maximum already.
  grow(vertices, triangles) {
    let vCap = this.vertices.capacity;
    let tCap = this.triangles.capacity;
    while (vCap - this.vertices.used < vertices && vCap < MAX_VERTICES) vCap *= 2;
    while (tCap - this.triangles.used < triangles && tCap < MAX_TRIANGLES) tCap *= 2;
    return this.resize(vCap, tCap);
  }

  // Room for `vertices` and `triangles` more, exactly (up to the maximum): no doubling, so
  // nothing unused is uploaded. False when nothing changed.
  reserve(vertices, triangles) {
    return this.resize(Math.max(this.vertices.capacity, this.vertices.used + vertices),
      Math.max(this.triangles.capacity, this.triangles.used + triangles));
  }

  // New buffers of `vCap` vertices and `tCap` triangles (at most the maximum, never
  // smaller) with the old contents; false when that is the present size.
  resize(vCap, tCap) {
    vCap = Math.min(vCap, MAX_VERTICES);
    tCap = Math.min(tCap, MAX_TRIANGLES);
    if (vCap === this.vertices.capacity && tCap === this.triangles.capacity) return false;
    const copy = (Type, old, n) => {
      const a = new Type(n);
      a.set(old);
      return a;
    };
    this.position = copy(Float32Array, this.position, 3 * vCap);
    this.normal = copy(Float32Array, this.normal, 3 * vCap);
    this.index = copy(Uint32Array, this.index, 3 * tCap);
    if (this.lines) this.lines = copy(Uint32Array, this.lines, 6 * tCap);
    this.vertices.grow(vCap);
    this.triangles.grow(tCap);
    this.disposeObjects();
    this.build();
    return true;
  }

  disposeObjects() {
    this.owner.group.remove(this.mesh);
    this.geometry.dispose();
    if (this.wire) {
      this.owner.wireGroup.remove(this.wire);
      this.lineGeometry.dispose();
      this.wire = null;
      this.lineGeometry = null;
      this.linesAttr = null;
    }
  }
}

// A chunk's place in a slab, and its bounding box (for the raycast's pre-filter and the
// prediction's brush query).
class Placement {
  constructor(slab, v0, nv, t0, nt) {
    this.slab = slab;
    this.v0 = v0;
    this.nv = nv;
    this.t0 = t0;
    this.nt = nt;
    this.box = new THREE.Box3();
  }

  positions() { return this.slab.position.subarray(3 * this.v0, 3 * (this.v0 + this.nv)); }
  normals() { return this.slab.normal.subarray(3 * this.v0, 3 * (this.v0 + this.nv)); }
  // triangle corners, slab vertex numbers (subtract v0 for chunk-local ones)
  indices() { return this.slab.index.subarray(3 * this.t0, 3 * (this.t0 + this.nt)); }

  updateBox() {
    const p = this.positions();
    const b = this.box.makeEmpty();
    let x0 = Infinity, y0 = Infinity, z0 = Infinity, x1 = -Infinity, y1 = -Infinity, z1 = -Infinity;
    for (let i = 0; i < p.length; i += 3) {
      const x = p[i], y = p[i + 1], z = p[i + 2];
      if (x < x0) x0 = x; if (x > x1) x1 = x;
      if (y < y0) y0 = y; if (y > y1) y1 = y;
      if (z < z0) z0 = z; if (z > z1) z1 = z;
    }
    if (p.length) b.set(new THREE.Vector3(x0, y0, z0), new THREE.Vector3(x1, y1, z1));
  }
}

export class PackedMesh {
  constructor({ group, wireGroup, material, wireMaterial }) {
    this.group = group;
    this.wireGroup = wireGroup;
    this.material = material;
    this.wireMaterial = wireMaterial;
    this.slabs = [];
    this.chunks = new Map();  // id -> Placement
    this.lines = false;
    // note: a slab from the start, empty: the first frame (the page waiting for the
    // session) compiles its material's shaders, not the frame that first draws the mesh
    this.addSlab(FIRST_VERTICES, 2 * FIRST_VERTICES);
  }

  // Makes room for `vertices` and `triangles` more in the newest slab (up to a slab's
  // maximum), so that the chunks of a snapshot are placed without a slab doubling (copying
  // every buffer) on the way. An estimate is fine: a shortfall grows the slab as before.
  reserve(vertices, triangles) {
    this.slabs[this.slabs.length - 1].reserve(vertices, triangles);
  }

  addSlab(vertices, triangles) {
    const slab = new Slab(this, vertices, triangles);
    if (this.lines) slab.showLines();
    this.slabs.push(slab);
    return slab;
  }

  // Places chunk `id` (replacing its old version): `positions`, `normals` (xyz each) and
  // `indices` (chunk-local vertex numbers) are copied into a slab.
  set(id, { positions, normals, indices }) {
    const nv = positions.length / 3;
    const nt = indices.length / 3;
    const old = this.chunks.get(id);
    let p = null;
    if (old && old.nv === nv && old.nt === nt) {
      p = old;  // note: same sizes (a move, no refinement): written in place
    } else {
      if (old) this.release(old);
      p = this.place(nv, nt);
      this.chunks.set(id, p);
    }
    const s = p.slab;
    s.position.set(positions, 3 * p.v0);
    s.normal.set(normals, 3 * p.v0);
    const ix = s.index;
    const base = p.v0;
    const o = 3 * p.t0;
    for (let i = 0; i < indices.length; ++i) ix[o + i] = indices[i] + base;
    this.upload(p, true);
    p.updateBox();
  }

  remove(id) {
    const p = this.chunks.get(id);
    if (!p) return;
    this.chunks.delete(id);
    this.release(p);
  }

  // Marks chunk `id`'s positions and normals for upload after an in-place edit of
  // positions() / normals() (its box is the caller's: Placement.updateBox()).
  touch(id) {
    const p = this.chunks.get(id);
    if (p) this.upload(p, false);
  }

  setWireframe(on) {
    this.lines = on;
    if (on) for (const s of this.slabs) s.showLines();
  }

  place(nv, nt) {
    for (const s of this.slabs) {
      const p = this.tryPlace(s, nv, nt);
      if (p) return p;
    }
    const last = this.slabs[this.slabs.length - 1];
    if (last && last.grow(nv, nt)) {
      const p = this.tryPlace(last, nv, nt);
      if (p) return p;
    }
    const s = this.addSlab(Math.min(MAX_VERTICES, Math.max(FIRST_VERTICES, 2 * nv)), Math.min(MAX_TRIANGLES, Math.max(2 * FIRST_VERTICES, 2 * nt)));
    return this.tryPlace(s, nv, nt);
  }

  tryPlace(s, nv, nt) {
    const v0 = s.vertices.allocate(nv);
    if (v0 < 0) return null;
    const t0 = s.triangles.allocate(nt);
    if (t0 < 0) {
      s.vertices.release(v0, nv);
      return null;
    }
    const p = new Placement(s, v0, nv, t0, nt);
    s.drawn();
    return p;
  }

  release(p) {
    const s = p.slab;
    s.index.fill(0, 3 * p.t0, 3 * (p.t0 + p.nt));
    s.indexAttr.addUpdateRange(3 * p.t0, 3 * p.nt);
    s.indexAttr.needsUpdate = true;
    if (s.lines) s.writeLines(p.t0, p.nt);
    s.vertices.release(p.v0, p.nv);
    s.triangles.release(p.t0, p.nt);
    s.drawn();
  }

  upload(p, topology) {
    const s = p.slab;
    s.positionAttr.addUpdateRange(3 * p.v0, 3 * p.nv);
    s.positionAttr.needsUpdate = true;
    s.normalAttr.addUpdateRange(3 * p.v0, 3 * p.nv);
    s.normalAttr.needsUpdate = true;
    if (!topology) return;
    s.indexAttr.addUpdateRange(3 * p.t0, 3 * p.nt);
    s.indexAttr.needsUpdate = true;
    if (s.lines) s.writeLines(p.t0, p.nt);
  }

  // The first surface hit of `ray` (THREE.Ray, world space; the mesh has no transform):
  // { point, normal (the hit face's, unit, not flipped), distance, chunkId } or null. Tests
  // only the triangles of chunks whose box the ray enters, nearest box first, and stops at
  // the first box beyond the nearest hit.
  raycast(ray) {
    const boxes = [];
    const at = new THREE.Vector3();
    for (const [id, p] of this.chunks) {
      if (p.box.isEmpty()) continue;
      const hit = ray.intersectBox(p.box, at);
      if (hit) boxes.push({ id, p, d: p.box.containsPoint(ray.origin) ? 0 : ray.origin.distanceTo(hit) });
    }
    boxes.sort((a, b) => a.d - b.d);
    let best = null;
    const o = ray.origin;
    const dir = ray.direction;
    for (const { id, p, d } of boxes) {
      if (best && d > best.distance) break;
      const pos = p.slab.position;
      const ix = p.indices();
      for (let i = 0; i < ix.length; i += 3) {
        const t = intersectTriangle(o, dir, pos, ix[i], ix[i + 1], ix[i + 2]);
        if (t > 0 && (!best || t < best.distance)) best = { distance: t, chunkId: id, a: ix[i], b: ix[i + 1], c: ix[i + 2], pos };
      }
    }
    if (!best) return null;
    const v = (k) => new THREE.Vector3(best.pos[3 * k], best.pos[3 * k + 1], best.pos[3 * k + 2]);
    const a = v(best.a);
    const normal = new THREE.Vector3().crossVectors(v(best.b).sub(a), v(best.c).sub(a)).normalize();
    return { point: ray.at(best.distance, new THREE.Vector3()), normal, distance: best.distance, chunkId: best.chunkId };
  }

  dispose() {
    for (const s of this.slabs) s.disposeObjects();
    this.slabs = [];
    this.chunks.clear();
  }
}

// Möller-Trumbore, both sides: the ray parameter of the hit, or -1.
function intersectTriangle(o, d, pos, ia, ib, ic) {
  const ax = pos[3 * ia], ay = pos[3 * ia + 1], az = pos[3 * ia + 2];
  const e1x = pos[3 * ib] - ax, e1y = pos[3 * ib + 1] - ay, e1z = pos[3 * ib + 2] - az;
  const e2x = pos[3 * ic] - ax, e2y = pos[3 * ic + 1] - ay, e2z = pos[3 * ic + 2] - az;
  const px = d.y * e2z - d.z * e2y, py = d.z * e2x - d.x * e2z, pz = d.x * e2y - d.y * e2x;
  const det = e1x * px + e1y * py + e1z * pz;
  if (Math.abs(det) < 1e-12) return -1;
  const inv = 1 / det;
  const tx = o.x - ax, ty = o.y - ay, tz = o.z - az;
  const u = (tx * px + ty * py + tz * pz) * inv;
  if (u < 0 || u > 1) return -1;
  const qx = ty * e1z - tz * e1y, qy = tz * e1x - tx * e1z, qz = tx * e1y - ty * e1x;
  const v = (d.x * qx + d.y * qy + d.z * qz) * inv;
  if (v < 0 || u + v > 1) return -1;
  return (e2x * qx + e2y * qy + e2z * qz) * inv;
}
