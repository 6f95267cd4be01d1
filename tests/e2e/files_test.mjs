// End-to-end: files in and out of the page (docs/web.md, "Files"), against the real server
// in Debian's Chromium.
//
//   node tests/e2e/files_test.mjs --server build/release/server/sculpt-server [--web-dir web/dist]
//
// 1. the base menu offers every primitive and the icosphere at every level GET /api/limits
//    allows, and no more;
// 2. a sculpted session downloaded from the page in each format is opened by an independent
//    reader here in Node: three.js's GLTFLoader (.glb), OBJLoader (.obj), PLYLoader (.ply) and
//    the draco3d decoder, the one three.js's DRACOLoader runs (.drc); each has the session's
//    faces, at the seq the page shows;
// 3. the .glb (which the page converts) and the .obj (which the server reads) uploaded from
//    the page's form each start a session with the same face count;
// 4. bad uploads (a malformed OBJ, a file that is no mesh) get a clear message naming the
//    file and the reason, and start nothing.
// Every wait is bounded; exit 0 pass, 1 fail, 2 usage, 77 skipped (support).

import { readFileSync, writeFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { join } from 'node:path';
import { pathToFileURL } from 'node:url';
import {
  check, CheckFailed, deadline, drag, joined, joinSession, launch, log, parkMouse, repo, runAndExit, Server, settle, setup,
} from './support.mjs';

const env = setup('files_test');
const server = new Server(env);
const viewport = { width: 800, height: 560 };
const contextOptions = { viewport, ignoreHTTPSErrors: env.tls, acceptDownloads: true };
let browser = null;
const clear = deadline(110_000, () => server.kill());

// the readers, from the page's own node_modules (three.js's loaders, the draco3d decoder)
const three = (p) => import(pathToFileURL(join(repo, 'web/node_modules/three', p)).href);
const { GLTFLoader } = await three('examples/jsm/loaders/GLTFLoader.js');
const { OBJLoader } = await three('examples/jsm/loaders/OBJLoader.js');
const { PLYLoader } = await three('examples/jsm/loaders/PLYLoader.js');
const draco3d = createRequire(join(repo, 'web/package.json'))('draco3d');

const arrayBuffer = (bytes) => bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);

// faces of a file, by a reader that is not the server's
async function facesOf(format, bytes) {
  if (format === 'glb') {
    const gltf = await new GLTFLoader().parseAsync(arrayBuffer(bytes), '');
    let faces = 0;
    gltf.scene.traverse((o) => {
      if (o.isMesh) faces += (o.geometry.index ? o.geometry.index.count : o.geometry.attributes.position.count) / 3;
    });
    return faces;
  }
  if (format === 'obj') {
    // note: OBJLoader makes unindexed triangles: three positions per face
    const group = new OBJLoader().parse(bytes.toString('utf8'));
    let faces = 0;
    group.traverse((o) => { if (o.isMesh) faces += o.geometry.attributes.position.count / 3; });
    return faces;
  }
  if (format === 'ply') {
    const g = new PLYLoader().parse(arrayBuffer(bytes));
    return g.index ? g.index.count / 3 : g.attributes.position.count / 3;
  }
  const decoder = await draco3d.createDecoderModule({});
  const d = new decoder.Decoder();
  const mesh = new decoder.Mesh();
  const status = d.DecodeArrayToMesh(bytes, bytes.length, mesh);
  if (!status.ok()) throw new CheckFailed(`draco3d cannot decode the .drc: ${status.error_msg()}`);
  const faces = mesh.num_faces();
  decoder.destroy(mesh);
  decoder.destroy(d);
  return faces;
}

async function downloadFrom(page, format) {
  await page.selectOption('#export-format', format);
  const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 20_000 }), page.click('#download')]);
  const path = join(server.dataDir, `download.${format}`);
  await dl.saveAs(path);
  return { path, name: dl.suggestedFilename(), bytes: readFileSync(path) };
}

// the landing page's upload of `path`: resolves to the new session's page state
async function upload(page, base, path) {
  await page.goto(`${base}/?name=uploader`, { timeout: 20_000 });
  await page.setInputFiles('#upload', path);
}

async function main() {
  const port = await server.start();
  const base = server.origin(port);
  log(`server up on ${base}`);
  browser = await launch(env);
  const context = await browser.newContext(contextOptions);
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));

  // 1. the base menu follows the server's limits
  const limits = await (await fetch(`${base}/api/limits`)).json();
  await page.goto(`${base}/`, { timeout: 20_000 });
  await page.waitForFunction((n) => document.querySelectorAll('#new-primitive option').length === n,
    limits.max_icosphere_level + 1 + limits.primitives.length - 1, { timeout: 20_000 });
  const offered = await page.$$eval('#new-primitive option', (os) => os.map((o) => o.value));
  const levels = offered.filter((v) => v.startsWith('icosphere:')).map((v) => Number(v.split(':')[1]));
  check(levels.length === limits.max_icosphere_level + 1 && Math.max(...levels) === limits.max_icosphere_level,
    `the base menu offers icosphere levels 0..${limits.max_icosphere_level}, the server's limit (${offered.join(', ')})`);
  check(['cube', 'plane', 'torus'].every((p) => offered.includes(p)), 'and every other primitive');

  // 2. a sculpted session, downloaded in every format
  const info = await server.create('files', 'icosphere:3');
  await joinSession(page, base, info, { name: 'ada', what: 'the page joined' });
  await drag(page, [-0.2, -0.25], [0.7, 0.2], 25);
  await settle(page, 'the stroke');
  await parkMouse(page);
  const faces = await page.evaluate(() => sculptTest.faces());
  const seq = await page.evaluate(() => sculptTest.seq());
  check(faces > 1280, `the stroke refined the sphere (${faces} faces at seq ${seq})`);
  const files = {};
  for (const format of ['glb', 'obj', 'ply', 'drc']) {
    const got = await downloadFrom(page, format);
    files[format] = got;
    const n = await facesOf(format, got.bytes);
    check(n === faces, `the .${format} download (${got.name}, ${got.bytes.length} bytes) opens in an independent reader with the session's ${faces} faces (got ${n})`);
    const last = await page.evaluate(() => sculptTest.lastDownload());
    check(last && last.seq === seq, `it is the session at the page's seq ${seq} (x-sculpt-seq ${last && last.seq})`);
  }

  // 3. uploads start sessions with the same faces: the .glb through the page's conversion,
  // the .obj read by the server
  for (const format of ['glb', 'obj']) {
    await upload(page, base, files[format].path);
    await page.waitForURL(/[?&]session=[^&]+&key=/, { timeout: 30_000 });
    await joined(page, `the session from the .${format}`, 30_000);
    const n = await page.evaluate(() => sculptTest.faces());
    check(n === faces, `uploading the .${format} starts a session with the same ${faces} faces (got ${n})`);
  }

  // 4. bad uploads say what is wrong, and stay on the form
  const badObj = join(server.dataDir, 'broken.obj');
  writeFileSync(badObj, 'v 0 0 0\nv 1 0 0\nf 1 2 3\n');
  await upload(page, base, badObj);
  await page.waitForFunction(() => document.querySelector('#upload-status').dataset.state === 'error', null, { timeout: 20_000 });
  let said = await page.textContent('#upload-status');
  check(/Cannot start a session from broken\.obj: upload: face 0: vertex index 2 out of range/.test(said) && !page.url().includes('session='),
    `a malformed OBJ is refused with the server's reason: "${said}"`);
  const notMesh = join(server.dataDir, 'notes.txt');
  writeFileSync(notMesh, 'hello');
  await upload(page, base, notMesh);
  await page.waitForFunction(() => document.querySelector('#upload-status').dataset.state === 'error', null, { timeout: 20_000 });
  said = await page.textContent('#upload-status');
  check(/notes\.txt is not a mesh file this page reads: choose an \.obj, \.ply, \.glb, \.drc file/.test(said), `a file that is no mesh is refused: "${said}"`);
  const fakeGlb = join(server.dataDir, 'fake.glb');
  writeFileSync(fakeGlb, 'not a glb at all');
  await upload(page, base, fakeGlb);
  await page.waitForFunction(() => document.querySelector('#upload-status').dataset.state === 'error', null, { timeout: 20_000 });
  said = await page.textContent('#upload-status');
  check(/fake\.glb cannot be read: it is not a glTF binary file/.test(said), `a broken .glb is refused: "${said}"`);

  check(errors.length === 0, `no page errors${errors.length ? `: ${errors.join('; ')}` : ''}`);
}

await runAndExit(main, { server, browser: () => browser, cancel: clear });
