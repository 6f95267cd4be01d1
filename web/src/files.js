// Files in and out of a session (docs/web.md, "Files"):
//
// - download(id, key, format, name): GET /api/export?session=ID&format=obj|ply|glb|drc with
//   the link's key in `x-sculpt-key` (never in a URL: URLs end up in logs and histories),
//   saved as "<name>.<format>". The server writes every format from its own mesh (welded,
//   the session's faces exactly; .glb by server/codec/glb.h), so a download is the session
//   as of the seq it names, whatever this page holds.
// - readUpload(file, limits): the CreateSessionRequest base of an uploaded file: OBJ, PLY and
//   Draco go to the server as they are (base64); a .glb is read here by three.js's GLTFLoader
//   (every mesh of its scene, node transforms applied), welded by position and sent as a
//   binary PLY, because the server does not read glTF (a JSON parser for one format, when
//   the page already has the reference reader).
// - loadLimits(): GET /api/limits (sculpt.v1.ServerLimits), what the base menu may offer.
//
// Errors are Error objects whose message is a sentence for the person at the page.

import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { mergeVertices } from 'three/examples/jsm/utils/BufferGeometryUtils.js';

export const EXPORT_FORMATS = [
  ['glb', 'glTF binary (.glb): Blender, three.js'],
  ['obj', 'OBJ'],
  ['ply', 'PLY (binary)'],
  ['drc', 'Draco (.drc)'],
];
export const UPLOAD_EXTENSIONS = ['.obj', '.ply', '.glb', '.drc'];

const DEFAULT_LIMITS = {
  max_upload_bytes: 64 << 20, max_session_faces: 5000000, max_icosphere_level: 7,
  primitives: ['icosphere', 'cube', 'plane', 'torus'],
};

export async function loadLimits() {
  try {
    const res = await fetch('/api/limits');
    if (!res.ok) return DEFAULT_LIMITS;
    const l = await res.json();
    return { ...l, max_upload_bytes: Number(l.max_upload_bytes) };
  } catch {
    return DEFAULT_LIMITS;
  }
}

// a file name from a session name: letters, digits, space, dot, dash and underscore
function fileName(name, format) {
  const base = (name || 'session').replace(/[^\p{L}\p{N} ._-]+/gu, '_').trim().slice(0, 80) || 'session';
  return `${base}.${format}`;
}

export async function download(sessionId, key, format, name) {
  const q = new URLSearchParams({ session: sessionId, format });
  const res = await fetch(`/api/export?${q}`, { headers: key ? { 'x-sculpt-key': key } : {} });
  if (!res.ok) {
    const data = await res.json().catch(() => ({}));
    throw new Error(data.message || `the server answered ${res.status}`);
  }
  const blob = await res.blob();
  const a = document.createElement('a');
  a.href = URL.createObjectURL(blob);
  a.download = fileName(name, format);
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 30_000);
  return { bytes: blob.size, seq: Number(res.headers.get('x-sculpt-seq') || 0), name: a.download };
}

function base64(bytes) {
  let s = '';
  // note: in slices: String.fromCharCode takes its arguments on the stack
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
  return btoa(s);
}

function extension(name) {
  const dot = name.lastIndexOf('.');
  return dot < 0 ? '' : name.slice(dot).toLowerCase();
}

// The base of a CreateSessionRequest for `file`: { upload: { format, data } }.
export async function readUpload(file, limits) {
  const ext = extension(file.name);
  const format = { '.obj': 'FORMAT_OBJ', '.ply': 'FORMAT_PLY', '.drc': 'FORMAT_DRACO', '.glb': 'GLB' }[ext];
  if (!format) {
    throw new Error(`${file.name} is not a mesh file this page reads: choose an ${UPLOAD_EXTENSIONS.join(', ')} file.`);
  }
  if (file.size === 0) throw new Error(`${file.name} is empty.`);
  let bytes = new Uint8Array(await file.arrayBuffer());
  let sent = format;
  if (format === 'GLB') {
    bytes = await glbToPly(bytes.buffer, file.name);
    sent = 'FORMAT_PLY';
  }
  const max = limits ? limits.max_upload_bytes : DEFAULT_LIMITS.max_upload_bytes;
  if (bytes.length > max) {
    throw new Error(`${file.name} is ${(bytes.length / 2 ** 20).toFixed(1)} MiB; this server takes uploads up to ${(max / 2 ** 20).toFixed(1)} MiB.`);
  }
  return { upload: { format: sent, data: base64(bytes) } };
}

// note: split vertices of a glTF (normal and texture seams) share their positions exactly;
// a tolerance far below any detail size the engine refines to welds them and nothing else
const WELD = 1e-6;

// Every triangle of every mesh in a .glb's default scene, in world space, welded by position,
// as a binary little-endian PLY (float x y z; uchar-int vertex_indices).
async function glbToPly(buffer, name) {
  let gltf;
  try {
    gltf = await new GLTFLoader().parseAsync(buffer, '');
  } catch (err) {
    const why = /DRACOLoader/.test(String(err))
      ? 'it is Draco-compressed glTF, which this page does not read: export it uncompressed'
      : 'it is not a glTF binary file';
    throw new Error(`${name} cannot be read: ${why}.`);
  }
  const positions = [];
  const indices = [];
  gltf.scene.updateMatrixWorld(true);
  gltf.scene.traverse((o) => {
    if (!o.isMesh || !o.geometry || !o.geometry.attributes.position) return;
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', o.geometry.attributes.position.clone());
    if (o.geometry.index) g.setIndex(o.geometry.index.clone());
    g.applyMatrix4(o.matrixWorld);
    const welded = mergeVertices(g, WELD);
    const base = positions.length / 3;
    const p = welded.attributes.position;
    for (let i = 0; i < p.count; ++i) positions.push(p.getX(i), p.getY(i), p.getZ(i));
    const idx = welded.index;
    for (let i = 0; i < idx.count; ++i) indices.push(base + idx.getX(i));
    g.dispose();
    welded.dispose();
  });
  if (!indices.length) throw new Error(`${name} holds no triangle mesh.`);
  // note: weld across meshes too (a model split into several primitives is one surface)
  const all = new THREE.BufferGeometry();
  all.setAttribute('position', new THREE.Float32BufferAttribute(positions, 3));
  all.setIndex(indices);
  const welded = mergeVertices(all, WELD);
  const p = welded.attributes.position;
  const idx = welded.index;
  const header = `ply\nformat binary_little_endian 1.0\ncomment from ${name.replace(/[\r\n]/g, ' ')}\n`
    + `element vertex ${p.count}\nproperty float x\nproperty float y\nproperty float z\n`
    + `element face ${idx.count / 3}\nproperty list uchar int vertex_indices\nend_header\n`;
  const head = new TextEncoder().encode(header);
  const out = new Uint8Array(head.length + p.count * 12 + (idx.count / 3) * 13);
  out.set(head);
  const view = new DataView(out.buffer);
  let at = head.length;
  for (let i = 0; i < p.count; ++i) {
    view.setFloat32(at, p.getX(i), true);
    view.setFloat32(at + 4, p.getY(i), true);
    view.setFloat32(at + 8, p.getZ(i), true);
    at += 12;
  }
  for (let t = 0; t < idx.count; t += 3) {
    view.setUint8(at, 3);
    for (let k = 0; k < 3; ++k) view.setInt32(at + 1 + 4 * k, idx.getX(t + k), true);
    at += 13;
  }
  all.dispose();
  welded.dispose();
  return out;
}
