// The decode worker: Draco chunk bytes in, typed arrays out (transferred, not copied), off
// the page's main thread, so a big snapshot or a stream of deltas never holds up input or
// drawing. Jobs are decoded one at a time in the order they were posted, and every answer
// names its job, so the page applies them in order.
//
// page -> worker: { job, chunks: [{ id, version, bytes: Uint8Array }], batchFaces }
// worker -> page: { job, batch, decoded, total, done, ms }   one message per batch of about
//                   `batchFaces` faces (a snapshot's progress), `done` on the last (an empty
//                   job gets one message); `ms` the batch's decoding time. `batch` holds the
//                   batch's chunks end to end, in three transferred arrays:
//                   { ids: Uint32Array, versions: Float64Array, vertices: Uint32Array,
//                     triangles: Uint32Array (per chunk), positions, normals: Float32Array
//                     (xyz), indices: Uint32Array (chunk-local vertex numbers) }
//                 { job, error }    a chunk that is not a Draco mesh (the job ends there)
//                 { ready }         the decoder is loaded (once, before any answer)
//                 { loadError }     the decoder could not be loaded
//
// note: one array per attribute per batch, not three per chunk: a 327,680-face snapshot
// (2,048 chunks) crosses to the page as about 30 buffers, not 6,144, and the page unpacks
// each batch with views (Replica), without a copy or an object per array.

import { loadDecoder } from './draco.js';

const ready = loadDecoder(new URL('../draco/', self.location.href)).then((decoder) => {
  self.postMessage({ ready: true });
  return decoder;
}, (err) => {
  self.postMessage({ loadError: err.message });
  return null;
});

// the decoded chunks of one batch, end to end
function pack(chunks, outs) {
  const n = outs.length;
  const batch = {
    ids: new Uint32Array(n), versions: new Float64Array(n), vertices: new Uint32Array(n), triangles: new Uint32Array(n),
  };
  let floats = 0;
  let corners = 0;
  for (const o of outs) {
    floats += o.positions.length;
    corners += o.indices.length;
  }
  batch.positions = new Float32Array(floats);
  batch.normals = new Float32Array(floats);
  batch.indices = new Uint32Array(corners);
  let f = 0;
  let c = 0;
  for (let i = 0; i < n; ++i) {
    const o = outs[i];
    batch.ids[i] = chunks[i].id;
    batch.versions[i] = chunks[i].version;
    batch.vertices[i] = o.positions.length / 3;
    batch.triangles[i] = o.indices.length / 3;
    batch.positions.set(o.positions, f);
    batch.normals.set(o.normals, f);
    batch.indices.set(o.indices, c);
    f += o.positions.length;
    c += o.indices.length;
  }
  return batch;
}

self.onmessage = async (e) => {
  const { job, chunks, batchFaces } = e.data;
  // note: every handler awaits the same promise, so jobs resume in the order they came
  const decoder = await ready;
  if (!decoder) return;
  let first = 0;  // of the batch
  let outs = [];
  let faces = 0;
  let t0 = performance.now();
  for (let i = 0; i < chunks.length; ++i) {
    const c = chunks[i];
    try {
      outs.push(decoder.decode(c.bytes));
    } catch (err) {
      self.postMessage({ job, error: `chunk ${c.id}: ${err.message}` });
      return;
    }
    faces += outs[outs.length - 1].indices.length / 3;
    const last = i + 1 === chunks.length;
    if (last || faces >= batchFaces) {
      const batch = pack(chunks.slice(first, i + 1), outs);
      const transfer = [batch.positions.buffer, batch.normals.buffer, batch.indices.buffer];
      self.postMessage({ job, batch, decoded: i + 1, total: chunks.length, done: last, ms: performance.now() - t0 }, transfer);
      first = i + 1;
      outs = [];
      faces = 0;
      t0 = performance.now();
    }
  }
  if (chunks.length === 0) self.postMessage({ job, batch: pack([], []), decoded: 0, total: 0, done: true, ms: 0 });
};
