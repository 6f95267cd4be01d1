// The official Draco decoder (npm draco3d, WASM), served by sculpt-server from ./draco/.
// It runs in the decode worker (decode_worker.js), never on the page's main thread.
//
//   const decoder = await loadDecoder(new URL('../draco/', self.location.href));
//   const { positions, normals, indices } = decoder.decode(bytes);   // typed arrays
//
// decode() throws on bytes that are not a Draco triangle mesh with positions and normals.

// In a worker: the draco3d wrapper (a classic script defining DracoDecoderModule) and its
// wasm from `base`.
export async function loadDecoder(base) {
  const wasmUrl = new URL('draco_decoder.wasm', base);
  const wasm = await fetch(wasmUrl).then((r) => {
    if (!r.ok) throw new Error(`cannot load ${wasmUrl}: HTTP ${r.status}`);
    return r.arrayBuffer();
  });
  importScripts(new URL('draco_decoder.js', base).href);
  const M = await globalThis.DracoDecoderModule({ wasmBinary: wasm });
  return new Decoder(M);
}

class Decoder {
  constructor(M) {
    this.M = M;
    this.decoder = new M.Decoder();
  }

  decode(bytes) {
    const M = this.M;
    const dec = this.decoder;
    const buf = new M.DecoderBuffer();
    const mesh = new M.Mesh();
    try {
      buf.Init(new Int8Array(bytes.buffer, bytes.byteOffset, bytes.byteLength), bytes.byteLength);
      if (dec.GetEncodedGeometryType(buf) !== M.TRIANGULAR_MESH) throw new Error('not a Draco mesh');
      const status = dec.DecodeBufferToMesh(buf, mesh);
      if (!status.ok()) throw new Error(`Draco: ${status.error_msg()}`);
      const nPoints = mesh.num_points();
      const nFaces = mesh.num_faces();
      const positions = this.attribute(mesh, M.POSITION, nPoints);
      const normals = this.attribute(mesh, M.NORMAL, nPoints);
      const bytesIdx = nFaces * 3 * 4;
      const ptr = M._malloc(bytesIdx);
      try {
        dec.GetTrianglesUInt32Array(mesh, bytesIdx, ptr);
        const indices = new Uint32Array(M.HEAPU32.buffer, ptr, nFaces * 3).slice();
        return { positions, normals, indices };
      } finally {
        M._free(ptr);
      }
    } finally {
      M.destroy(mesh);
      M.destroy(buf);
    }
  }

  attribute(mesh, type, nPoints) {
    const M = this.M;
    const dec = this.decoder;
    const id = dec.GetAttributeId(mesh, type);
    if (id < 0) throw new Error(type === M.POSITION ? 'no positions' : 'no normals');
    const attr = dec.GetAttribute(mesh, id);
    const n = nPoints * attr.num_components();
    if (attr.num_components() !== 3) throw new Error('expected 3 components');
    const ptr = M._malloc(n * 4);
    try {
      dec.GetAttributeDataArrayForAllPoints(mesh, attr, M.DT_FLOAT32, n * 4, ptr);
      return new Float32Array(M.HEAPF32.buffer, ptr, n).slice();
    } finally {
      M._free(ptr);
    }
  }
}
