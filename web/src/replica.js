// The page's replica of the session mesh: chunk id -> the server's geometry of that chunk
// (positions, normals, chunk-local indices, decoded from Draco in the decode worker), and
// its Draco bytes for the hash. Snapshots and deltas are decoded off the main thread and
// applied in the order they arrived; a snapshot is split between two workers and its
// chunks are applied batch by batch, so a big one shows its progress while it decodes. Normals come from the server, so
// a vertex on a chunk seam has the same position and normal in both chunks (one session
// grid): no seam shows.
//
//   const replica = new Replica(workerUrl, { onChunk, onRemove, onApplied, onProgress, onError });
//   await replica.ready;                                           // the decoders are loaded
//   replica.applySnapshot(snapshot); replica.applyDelta(delta);   // queued, applied in order
//   replica.faces; replica.seq; replica.hash(); replica.chunks.get(id).positions ...
//   replica.dispose();
//
// Callbacks: onChunk(id, chunk, old) a new version of chunk id (or a new chunk) is in
// `replica.chunks` (`old`: the version it replaced, or undefined); onRemove(id); onApplied(kind, message, changedIds) after a whole
// snapshot ('snapshot') or delta ('delta') is in, with the ids of the chunks it set or
// removed; onProgress(decoded, total) while a snapshot decodes; onError(text) when the
// decoder fails (bytes that are not Draco: the replica stops applying).

import { num } from './net.js';

// faces per answer of the worker while a snapshot decodes (progress and partial drawing)
const SNAPSHOT_BATCH_FACES = 32768;

export class Replica {
  constructor(workerUrl, { onChunk, onRemove, onApplied, onProgress, onError }) {
    this.onChunk = onChunk;
    this.onRemove = onRemove;
    this.onApplied = onApplied;
    this.onProgress = onProgress;
    this.onError = onError;
    this.chunks = new Map();  // id -> { version, faces, draco, positions, normals, indices }
    this.faces = 0;
    this.seq = 0;
    this.grid = null;
    this.decodeMs = 0;        // of the last message: posted to the worker -> applied
    this.workerMs = 0;        // of the last message: the workers' decoding time (summed)
    // of the last message, in ms: posting it to the workers (copying its chunks' bytes), the
    // main thread's time applying the workers' answers, from posted to the first answer
    this.timing = { postMs: 0, mainMs: 0, firstAnswerMs: 0 };
    this.failed = false;
    this.queue = [];          // jobs posted, not applied yet: { job, kind, message, ... }
    this.early = [];          // answers to jobs behind the head, in arrival order
    this.nextJob = 1;
    // note: a snapshot is split between the workers (one per core, two at most); a delta
    // goes to the first
    const n = Math.max(1, Math.min(2, navigator.hardwareConcurrency || 1));
    let loaded = 0;
    let resolveReady;
    // resolves once every worker has loaded its decoder (false: one could not)
    this.ready = new Promise((r) => { resolveReady = r; });
    this.workers = Array.from({ length: n }, () => {
      const w = new Worker(workerUrl);
      w.onmessage = (e) => {
        if (e.data.ready) {
          loaded += 1;
          if (loaded === n) resolveReady(true);
        } else {
          this.answer(e.data);
        }
      };
      w.onerror = (e) => this.fail(`the decode worker failed: ${e.message || 'cannot load it'}`);
      return w;
    });
    this.resolveReady = resolveReady;
  }

  // whether messages are still being decoded
  get busy() { return this.queue.length > 0; }

  applySnapshot(snapshot) {
    this.post('snapshot', snapshot, snapshot.chunks, SNAPSHOT_BATCH_FACES, this.workers.length);
  }

  applyDelta(delta) {
    // note: a delta is applied in one piece (one answer), so no frame shows half of it
    this.post('delta', delta, delta.updates, Infinity, 1);
  }

  // one job in `parts` pieces, piece k to worker k
  post(kind, message, updates, batchFaces, parts) {
    if (this.failed) return;
    const job = this.nextJob++;
    const t0 = performance.now();
    // note: copies, so the bytes kept for the hash do not pin the whole received message
    const chunks = updates.map((c) => ({ id: c.chunkId, version: num(c.version), bytes: c.draco.slice() }));
    const bytes = new Map(chunks.map((c) => [c.id, c.bytes]));
    const head = {
      job, kind, message, bytes, started: false, changed: [], t0, workerMs: 0,
      parts, partsDone: 0, decoded: 0, total: chunks.length, postMs: 0, mainMs: 0, firstAnswerMs: 0,
    };
    this.queue.push(head);
    const per = Math.ceil(chunks.length / parts);
    for (let k = 0; k < parts; ++k) this.workers[k].postMessage({ job, chunks: chunks.slice(k * per, (k + 1) * per), batchFaces });
    head.postMs = performance.now() - t0;
  }

  answer(data) {
    if (data.loadError) return this.fail(`cannot load the Draco decoder: ${data.loadError}`);
    const head = this.queue[0];
    if (!head || data.job < head.job) return;  // note: after a failure, or disposed
    if (data.job !== head.job) {
      this.early.push(data);  // a later job's piece, decoded before the head's last piece
      return;
    }
    if (data.error) return this.fail(data.error);
    const t0 = performance.now();
    if (!head.started) {
      head.firstAnswerMs = t0 - head.t0;
      this.begin(head);
    }
    head.workerMs += data.ms;
    const b = data.batch;
    // note: a snapshot's chunks are views into their batch's arrays (no copy: a batch stays
    // in memory while one of its chunks is current, at most the snapshot's size again); a
    // delta's are copied, so that a chunk no stroke touches again cannot pin a delta's worth
    const own = head.kind === 'delta' ? (a) => a.slice() : (a) => a;
    let v = 0;
    let t = 0;
    for (let i = 0; i < b.ids.length; ++i) {
      const nv = b.vertices[i];
      const nt = b.triangles[i];
      this.set({
        id: b.ids[i], version: b.versions[i], positions: own(b.positions.subarray(3 * v, 3 * (v + nv))),
        normals: own(b.normals.subarray(3 * v, 3 * (v + nv))), indices: own(b.indices.subarray(3 * t, 3 * (t + nt))),
      }, head);
      v += nv;
      t += nt;
    }
    head.decoded += b.ids.length;
    if (head.kind === 'snapshot') this.onProgress(head.decoded, head.total);
    head.mainMs += performance.now() - t0;
    if (data.done) head.partsDone += 1;
    if (head.partsDone < head.parts) return;
    this.queue.shift();
    const m = head.message;
    this.seq = head.kind === 'snapshot' ? num(m.seq) : Math.max(this.seq, num(m.seq));
    this.decodeMs = performance.now() - head.t0;
    this.workerMs = head.workerMs;
    this.timing = { postMs: head.postMs, mainMs: head.mainMs, firstAnswerMs: head.firstAnswerMs };
    this.onApplied(head.kind, m, head.changed);
    // the answers that came early for the new head, in their order
    const next = this.queue[0];
    if (!next) return;
    const mine = this.early.filter((d) => d.job === next.job);
    this.early = this.early.filter((d) => d.job !== next.job);
    for (const d of mine) this.answer(d);
  }

  // before a message's first chunk: a snapshot drops the chunks it does not hold, a delta
  // its removed chunks
  begin(head) {
    head.started = true;
    const m = head.message;
    if (head.kind === 'snapshot') {
      this.grid = m.grid;
      const keep = new Set(m.chunks.map((c) => c.chunkId));
      for (const id of [...this.chunks.keys()]) if (!keep.has(id)) this.remove(id, head);
      // note: a snapshot replaces every chunk, whatever its version
      for (const c of this.chunks.values()) c.version = -1;
    } else {
      for (const id of m.removedChunks) this.remove(id, head);
    }
  }

  set(r, head) {
    const old = this.chunks.get(r.id);
    if (old && old.version >= r.version) return;  // note: versions only grow
    const faces = r.indices.length / 3;
    if (old) this.faces -= old.faces;
    this.chunks.set(r.id, {
      version: r.version, faces, draco: head.bytes.get(r.id),
      positions: r.positions, normals: r.normals, indices: r.indices,
    });
    this.faces += faces;
    head.changed.push(r.id);
    this.onChunk(r.id, this.chunks.get(r.id), old);
  }

  remove(id, head) {
    const old = this.chunks.get(id);
    if (!old) return;
    this.chunks.delete(id);
    this.faces -= old.faces;
    if (head) head.changed.push(id);
    this.onRemove(id);
  }

  fail(text) {
    if (this.failed) return;
    this.failed = true;
    this.resolveReady(false);
    this.queue = [];
    this.early = [];
    this.onError(text);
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
    for (const w of this.workers) w.terminate();
    this.queue = [];
    this.early = [];
    for (const id of [...this.chunks.keys()]) this.remove(id, null);
  }
}
