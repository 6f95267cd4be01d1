// The decode worker: Draco chunk bytes in, typed arrays out (transferred, not copied), off
// the page's main thread, so a big snapshot or a stream of deltas never holds up input or
// drawing. Jobs are decoded one at a time in the order they were posted, and every answer
// names its job, so the page applies them in order.
//
// page -> worker: { job, chunks: [{ id, version, bytes: Uint8Array }], batchFaces }
// worker -> page: { job, results: [{ id, version, positions, normals, indices }], decoded,
//                   total, done, ms }   one message per batch of about `batchFaces` faces (a
//                   snapshot's progress), `done` on the last (an empty job gets one message);
//                   `ms` the batch's decoding time
//                 { job, error }    a chunk that is not a Draco mesh (the job ends there)
//                 { ready }         the decoder is loaded (once, before any answer)
//                 { loadError }     the decoder could not be loaded

import { loadDecoder } from './draco.js';

const ready = loadDecoder(new URL('../draco/', self.location.href)).then((decoder) => {
  self.postMessage({ ready: true });
  return decoder;
}, (err) => {
  self.postMessage({ loadError: err.message });
  return null;
});

self.onmessage = async (e) => {
  const { job, chunks, batchFaces } = e.data;
  // note: every handler awaits the same promise, so jobs resume in the order they came
  const decoder = await ready;
  if (!decoder) return;
  let results = [];
  let transfer = [];
  let faces = 0;
  let t0 = performance.now();
  for (let i = 0; i < chunks.length; ++i) {
    const c = chunks[i];
    let out;
    try {
      out = decoder.decode(c.bytes);
    } catch (err) {
      self.postMessage({ job, error: `chunk ${c.id}: ${err.message}` });
      return;
    }
    results.push({ id: c.id, version: c.version, ...out });
    transfer.push(out.positions.buffer, out.normals.buffer, out.indices.buffer);
    faces += out.indices.length / 3;
    const last = i + 1 === chunks.length;
    if (last || faces >= batchFaces) {
      self.postMessage({ job, results, decoded: i + 1, total: chunks.length, done: last, ms: performance.now() - t0 }, transfer);
      results = [];
      transfer = [];
      faces = 0;
      t0 = performance.now();
    }
  }
  if (chunks.length === 0) self.postMessage({ job, results, decoded: 0, total: 0, done: true, ms: 0 });
};
