// The page's replica of the session mesh: chunk id -> one THREE.BufferGeometry (positions and
// normals from the decoded Draco, indices), replaced when its update arrives and removed
// with its chunk. Normals come from the server, so a vertex on a chunk seam has the same
// position and normal in both chunks (one session grid): no seam shows.
//
//   const replica = new Replica(decoder, { onAdd, onReplace, onRemove, onReset });
//   replica.applySnapshot(snapshot); replica.applyDelta(delta);
//   replica.faces; replica.seq; replica.hash();
//   replica.dispose();

import * as THREE from 'three';
import { num } from './net.js';

export class Replica {
  constructor(decoder, { onAdd, onRemove, onReset }) {
    this.decoder = decoder;
    this.onAdd = onAdd;        // (id, geometry): a new geometry for chunk id (replacing any)
    this.onRemove = onRemove;  // (id)
    this.onReset = onReset;    // (grid): every chunk is about to be replaced (snapshot)
    this.chunks = new Map();   // id -> { version, geometry, faces }
    this.faces = 0;
    this.seq = 0;
    this.grid = null;
    this.decodeMs = 0;         // of the last message
  }

  applySnapshot(snapshot) {
    const t0 = performance.now();
    this.grid = snapshot.grid;
    this.onReset(snapshot.grid);
    for (const id of [...this.chunks.keys()]) this.remove(id);
    for (const c of snapshot.chunks) this.update(c);
    this.seq = num(snapshot.seq);
    this.decodeMs = performance.now() - t0;
  }

  applyDelta(delta) {
    const t0 = performance.now();
    for (const id of delta.removedChunks) this.remove(id);
    for (const c of delta.updates) this.update(c);
    this.seq = Math.max(this.seq, num(delta.seq));
    this.decodeMs = performance.now() - t0;
  }

  update(chunk) {
    const version = num(chunk.version);
    const old = this.chunks.get(chunk.chunkId);
    if (old && old.version >= version) return;  // note: versions only grow
    const { positions, normals, indices } = this.decoder.decode(chunk.draco);
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
    geometry.setAttribute('normal', new THREE.BufferAttribute(normals, 3));
    geometry.setIndex(new THREE.BufferAttribute(indices, 1));
    geometry.computeBoundingSphere();
    geometry.computeBoundingBox();
    if (old) {
      this.faces -= old.faces;
      old.geometry.dispose();
    }
    const faces = indices.length / 3;
    // note: a copy, so the bytes do not pin the whole received message buffer
    this.chunks.set(chunk.chunkId, { version, geometry, faces, draco: chunk.draco.slice() });
    this.faces += faces;
    this.onAdd(chunk.chunkId, geometry);
  }

  remove(id) {
    const old = this.chunks.get(id);
    if (!old) return;
    this.chunks.delete(id);
    this.faces -= old.faces;
    this.onRemove(id);
    old.geometry.dispose();
  }

  // FNV-1a (32-bit) over every chunk's id and Draco bytes in chunk id order: two pages
  // with equal hashes hold the same geometry (the e2e test compares them).
  hash() {
    let h = 0x811c9dc5;
    const mix = (b) => {
      h ^= b;
      h = Math.imul(h, 0x01000193) >>> 0;
    };
    for (const id of [...this.chunks.keys()].sort((a, b) => a - b)) {
      mix(id & 255); mix((id >>> 8) & 255); mix((id >>> 16) & 255); mix(id >>> 24);
      for (const b of this.chunks.get(id).draco) mix(b);
    }
    return h.toString(16).padStart(8, '0');
  }

  dispose() {
    for (const id of [...this.chunks.keys()]) this.remove(id);
  }
}
