// npm run build: web/ -> web/dist, everything the page needs, nothing fetched at run time.
//
//   dist/index.html               the page (references the hashed bundle below)
//   dist/assets/app-<hash>.js     src/main.js + three + protobufjs + the generated messages
//   dist/assets/decode-<hash>.js  src/decode_worker.js (the Draco decode worker; its name is
//                                 built into app-<hash>.js)
//   dist/assets/app-<hash>.css    src/style.css
//   dist/draco/draco_decoder.js   the official draco3d decoder (its wrapper and wasm), copied
//   dist/draco/draco_decoder.wasm
//
// Files under dist/assets/ carry a content hash: the server caches them for a year; the
// rest are revalidated (docs/web.md).
import { build } from 'esbuild';
import { execFileSync } from 'node:child_process';
import { copyFileSync, mkdirSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { dirname, join, relative } from 'node:path';
import { fileURLToPath } from 'node:url';

const web = join(dirname(fileURLToPath(import.meta.url)), '..');
const dist = join(web, 'dist');
const t0 = Date.now();

// 1. protobuf code from proto/ (static module: no reflection, no eval at run time)
mkdirSync(join(web, 'gen'), { recursive: true });
execFileSync(process.execPath, [
  join(web, 'node_modules/protobufjs-cli/bin/pbjs'),
  '-t', 'static-module', '-w', 'es6', '--force-number',
  '--no-create', '--no-verify', '--no-convert', '--no-delimited', '--no-comments',
  '-o', join(web, 'gen/sculpt.js'),
  join(web, '../proto/sculpt/v1/sculpt.proto'),
], { stdio: 'inherit' });

// 2. the decode worker (a classic script: it loads the draco3d wrapper with importScripts),
// then the bundle, which names the worker's hashed file
rmSync(dist, { recursive: true, force: true });
const common = {
  bundle: true,
  target: ['chrome110', 'firefox115', 'safari16'],
  minify: true,
  sourcemap: true,
  outdir: join(dist, 'assets'),
  entryNames: '[name]-[hash]',
  metafile: true,
  logLevel: 'warning',
  legalComments: 'linked',
};
const worker = await build({ ...common, entryPoints: { decode: join(web, 'src/decode_worker.js') }, format: 'iife' });
const workerJs = Object.keys(worker.metafile.outputs).map((p) => relative(join(dist, 'assets'), join(process.cwd(), p))).find((p) => p.endsWith('.js'));
const result = await build({
  ...common,
  entryPoints: { app: join(web, 'src/main.js') },
  format: 'esm',
  define: { DECODE_WORKER: JSON.stringify(workerJs) },
});
const outputs = Object.keys(result.metafile.outputs).map((p) => relative(dist, join(process.cwd(), p)));
const js = outputs.find((p) => p.endsWith('.js'));
const css = outputs.find((p) => p.endsWith('.css'));
if (!js) throw new Error('esbuild produced no .js bundle');

// 3. the Draco decoder, copied from the draco3d package
mkdirSync(join(dist, 'draco'), { recursive: true });
copyFileSync(join(web, 'node_modules/draco3d/draco_decoder_nodejs.js'), join(dist, 'draco/draco_decoder.js'));
copyFileSync(join(web, 'node_modules/draco3d/draco_decoder.wasm'), join(dist, 'draco/draco_decoder.wasm'));

// 4. the page
let html = readFileSync(join(web, 'index.html'), 'utf8');
html = html.replace('<!-- app.css -->', css ? `<link rel="stylesheet" href="${css}">` : '');
html = html.replace('<!-- app.js -->', `<script type="module" src="${js}"></script>`);
writeFileSync(join(dist, 'index.html'), html);

console.log(`web build: assets/${workerJs}, ${outputs.filter((p) => !p.endsWith('.map')).join(', ')}, draco/ in ${Date.now() - t0} ms`);
