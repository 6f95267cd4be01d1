// End-to-end undo per participant (docs/server.md, "Undo"): the real sculpt-server and two
// pages in headless Chromium (Debian's `chromium`, driven by playwright-core).
//
//   node tests/e2e/undo_test.mjs --server build/release/server/sculpt-server [--web-dir web/dist]
//
// 1. page A (alice) creates a session, page B (bob) opens its editor link;
// 2. A strokes the upper part of the model, B the lower part, apart;
// 3. Ctrl+Z in A takes back A's stroke and not B's newer one: both pages show the faces of
//    B's stroke alone; Ctrl+Shift+Z in A brings hers back;
// 4. B strokes over A's stroke; Ctrl+Z in A is refused: the page shows the server's message
//    naming "bob (participant ID)", and the mesh stays as it is.
// The helpers are browser_test.mjs's (until tests/e2e/support.mjs holds them). Every wait is
// bounded; the server is stopped whatever happens. Exit 0 on success, 1 on a failed check,
// 2 on bad usage, 77 (skipped) when chromium, the page or web/node_modules is missing unless
// SCULPT_E2E_REQUIRED=1.

import { execFileSync, spawn } from 'node:child_process';
import { existsSync, mkdtempSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const repo = resolve(dirname(fileURLToPath(import.meta.url)), '../..');
const TOTAL_TIMEOUT_MS = 150_000;
const t0 = Date.now();

function arg(name, fallback) {
  const i = process.argv.indexOf(`--${name}`);
  if (i >= 0 && i + 1 < process.argv.length) return process.argv[i + 1];
  return process.env[`SCULPT_E2E_${name.toUpperCase().replace(/-/g, '_')}`] ?? fallback;
}
const serverBin = arg('server', '');
const webDir = resolve(arg('web-dir', join(repo, 'web/dist')));
const chromiumPath = arg('chromium', '/usr/bin/chromium');
const headed = process.argv.includes('--headed');
const tls = false;
// note: software GL renders every frame on the CPU: a small window keeps the test quick
// note: as wide as browser_test.mjs: at 640 px the panel covers the left of the model
const viewport = { width: 960, height: 640 };

function log(msg) {
  console.log(`[e2e ${((Date.now() - t0) / 1000).toFixed(1)}s] ${msg}`);
}
function usage(why) {
  console.error(`undo_test: ${why}\nusage: node tests/e2e/undo_test.mjs --server PATH [--web-dir DIR] [--chromium PATH]`);
  process.exit(2);
}
function missing(why) {
  if (process.env.SCULPT_E2E_REQUIRED === '1') usage(why);
  console.log(`undo_test: skipped: ${why}`);
  process.exit(77);
}
if (!serverBin || !existsSync(serverBin)) usage(`no server binary at '${serverBin}'`);
if (!existsSync(join(webDir, 'index.html'))) missing(`no built page in ${webDir}: run \`cd web && npm ci && npm run build\``);
if (!existsSync(chromiumPath)) missing(`no chromium at ${chromiumPath}: apt-get install chromium`);
if (!existsSync(join(repo, 'web/node_modules/playwright-core'))) missing('no web/node_modules: run `cd web && npm ci`');
if (Number(process.versions.node.split('.')[0]) < 20) missing(`playwright-core needs Node.js >= 20, this is ${process.versions.node}`);

const requireWeb = createRequire(join(repo, 'web/package.json'));
const { chromium } = requireWeb('playwright-core');

class CheckFailed extends Error {}
function check(cond, what) {
  if (!cond) throw new CheckFailed(what);
  log(`ok: ${what}`);
}

// --- the server ---------------------------------------------------------------------
const dataDir = mkdtempSync(join(tmpdir(), 'sculpt-e2e-undo-'));
let server = null;
let serverLog = '';
const tlsArgs = [];
if (tls) {
  const cert = join(dataDir, 'server.crt');
  const key = join(dataDir, 'server.key');
  execFileSync('openssl', ['req', '-x509', '-newkey', 'rsa:2048', '-nodes', '-days', '1', '-subj', '/CN=localhost',
    '-addext', 'subjectAltName=DNS:localhost,IP:127.0.0.1', '-keyout', key, '-out', cert], { stdio: 'ignore' });
  tlsArgs.push('--tls-cert', cert, '--tls-key', key);
}
// note: the certificate names localhost, so that is the page's origin over TLS
const origin = (port) => (tls ? `https://localhost:${port}` : `http://127.0.0.1:${port}`);
const contextOptions = { viewport, ignoreHTTPSErrors: tls };

function startServer(httpPort = 0) {
  serverLog = '';
  return new Promise((resolveStart, reject) => {
    server = spawn(serverBin, ['serve', '--bind', '127.0.0.1', '--grpc-port', '0', '--http-port', String(httpPort),
      '--data-dir', join(dataDir, 'data'), '--web-dir', webDir, ...tlsArgs,
      // note: under the sanitizers every dab takes ~10x longer and the default engine budget
      // would refuse the drags; the budgets have their own tests (HostileBudget)
      '--max-engine-ms-per-second', '100000'], { stdio: ['ignore', 'ignore', 'pipe'] });
    const timer = setTimeout(() => reject(new Error(`server did not listen within 20 s:\n${serverLog}`)), 20_000);
    server.stderr.setEncoding('utf8');
    server.stderr.on('data', (chunk) => {
      serverLog += chunk;
      const m = serverLog.match(/msg=listening .*http=127\.0\.0\.1:(\d+)/);
      if (m) {
        clearTimeout(timer);
        resolveStart(Number(m[1]));
      }
    });
    server.on('exit', (code, signal) => {
      clearTimeout(timer);
      reject(new Error(`server exited (${code ?? signal}) before listening:\n${serverLog}`));
    });
  });
}

// SIGTERM, SIGKILL after 10 s; the exit status (null when it had to be killed).
async function stopServer() {
  if (!server) return null;
  if (server.exitCode !== null || server.signalCode !== null) return server.exitCode;
  const exited = new Promise((r) => server.once('exit', (code) => r(code)));
  server.kill('SIGTERM');
  const timer = setTimeout(() => server.kill('SIGKILL'), 10_000);
  const code = await exited;
  clearTimeout(timer);
  return code;
}

// --- page helpers -------------------------------------------------------------------
async function waitFor(page, fn, arg, what, timeout = 20_000) {
  try {
    await page.waitForFunction(fn, arg, { timeout, polling: 100 });
  } catch (err) {
    const state = await page.evaluate(() => window.sculptTest && ({
      faces: sculptTest.faces(), seq: sculptTest.seq(), state: sculptTest.state(),
      pending: sculptTest.pendingDabs(), error: sculptTest.lastError() })).catch(() => null);
    throw new CheckFailed(`timed out (${timeout} ms) waiting for ${what}; page: ${JSON.stringify(state)}`);
  }
}

// The WebGL canvas (drawing buffer preserved) averaged down to 160x100 grey levels.
function pixels(page) {
  return page.evaluate(() => {
    const src = document.querySelector('#view');
    const c = document.createElement('canvas');
    c.width = 160;
    c.height = 100;
    const g = c.getContext('2d');
    g.drawImage(src, 0, 0, c.width, c.height);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    const out = new Array(c.width * c.height);
    for (let i = 0; i < out.length; ++i) out[i] = (d[4 * i] + d[4 * i + 1] + d[4 * i + 2]) / 3;
    return out;
  });
}

// Share of cells whose grey level differs by more than 6 (of 255).
function difference(a, b) {
  let n = 0;
  for (let i = 0; i < a.length; ++i) if (Math.abs(a[i] - b[i]) > 6) n += 1;
  return n / a.length;
}

async function stats(page) {
  return page.evaluate(() => ({
    faces: sculptTest.faces(), seq: sculptTest.seq(), hash: sculptTest.hash(),
    domFaces: Number(document.querySelector('#faces').textContent),
  }));
}

// A left-button drag across the model, from and to fractions of its screen radius.
async function drag(page, from, to, steps = 40) {
  const p = await page.evaluate(() => {
    const [x, y, z] = sculptTest.target();
    const c = sculptTest.project(x, y, z);
    const r = sculptTest.project(x + sculptTest.scale(), y, z);
    return { cx: c.x, cy: c.y, r: Math.hypot(r.x - c.x, r.y - c.y) };
  });
  const at = ([fx, fy]) => [p.cx + fx * p.r, p.cy + fy * p.r];
  const [x0, y0] = at(from);
  const [x1, y1] = at(to);
  await page.mouse.move(x0, y0);
  await page.mouse.down();
  for (let i = 1; i <= steps; ++i) {
    await page.mouse.move(x0 + ((x1 - x0) * i) / steps, y0 + ((y1 - y0) * i) / steps);
    await page.waitForTimeout(15);
  }
  await page.mouse.up();
}

async function settle(page, what) {
  // every dab sent came back in a delta, and the page's seq is the server's
  await waitFor(page, () => sculptTest.dabsSent() > 0 && sculptTest.pendingDabs() === 0, null, `${what}: every dab echoed in a delta`);
}

// move the pointer off the canvas: no brush ring, no cursor in others' views
async function parkMouse(page) {
  await page.mouse.move(2, viewport.height - 2);
  await page.waitForTimeout(300);
}

// --- the test -----------------------------------------------------------------------
let browser = null;
const deadline = setTimeout(() => {
  console.error(`[e2e] FAIL: the whole test took longer than ${TOTAL_TIMEOUT_MS / 1000} s`);
  if (server) server.kill('SIGKILL');
  process.exit(1);
}, TOTAL_TIMEOUT_MS);

async function main() {
  const port = await startServer();
  const base = origin(port);
  log(`server up on ${base} (data ${dataDir})`);
  browser = await chromium.launch({
    executablePath: chromiumPath,
    headless: !headed,
    args: [...(headed ? [] : ['--headless']), '--no-sandbox', '--disable-gpu', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  });
  const errors = [];
  const pageA = await (await browser.newContext(contextOptions)).newPage();
  pageA.on('pageerror', (e) => errors.push(`A: ${e.message}`));
  await pageA.goto(`${base}/?name=alice`, { timeout: 20_000 });
  await pageA.fill('#new-name', 'e2e-undo');
  await pageA.click('#create-button');
  await pageA.waitForURL(/[?&]session=[^&]+&key=[A-Za-z0-9_-]{22,}/, { timeout: 20_000 });
  const editorLink = await pageA.evaluate(() => sculptTest.editorLink());
  await waitFor(pageA, () => window.sculptTest && sculptTest.connected() && sculptTest.faces() > 0 && sculptTest.drawn(), null, 'page A: joined, snapshot drawn');
  const pageB = await (await browser.newContext(contextOptions)).newPage();
  pageB.on('pageerror', (e) => errors.push(`B: ${e.message}`));
  await pageB.goto(`${editorLink}&name=bob`, { timeout: 20_000 });
  await waitFor(pageB, () => window.sculptTest && sculptTest.connected() && sculptTest.drawn(), null, 'page B: joined, snapshot drawn');
  const bId = await pageB.evaluate(() => sculptTest.participantId());
  await parkMouse(pageA);
  const base0 = await stats(pageA);

  // apart: A across the upper part, B across the lower part
  const upper = [[-0.5, -0.55], [0.1, -0.6]];
  await drag(pageA, ...upper, 30);
  await settle(pageA, 'page A');
  await parkMouse(pageA);
  const afterA = await stats(pageA);
  check(afterA.faces > base0.faces, `A's stroke refined the mesh (${base0.faces} -> ${afterA.faces} faces)`);
  await drag(pageB, [-0.1, 0.6], [0.5, 0.55], 30);
  await settle(pageB, 'page B');
  await parkMouse(pageB);
  const afterAB = await stats(pageB);
  check(afterAB.faces > afterA.faces, `B's stroke refined it too (${afterAB.faces} faces)`);
  await waitFor(pageA, (seq) => sculptTest.seq() >= seq, afterAB.seq, 'page A at page B\'s seq');

  // Ctrl+Z in A: her stroke goes, his newer one stays
  const bobAlone = afterAB.faces - (afterA.faces - base0.faces);
  await pageA.keyboard.press('Control+z');
  await waitFor(pageB, (faces) => sculptTest.faces() === faces, bobAlone, `page B shows B's stroke alone (${bobAlone} faces)`);
  await waitFor(pageA, (faces) => sculptTest.faces() === faces, bobAlone, 'page A too');
  check((await stats(pageA)).hash === (await stats(pageB)).hash, 'both pages hold the same chunks');
  log('ok: Ctrl+Z in A undid A\'s stroke, not B\'s newer one');
  await pageA.keyboard.press('Control+Shift+z');
  await waitFor(pageB, (faces) => sculptTest.faces() === faces, afterAB.faces, 'redo: A\'s stroke is back in page B');
  log('ok: Ctrl+Shift+Z in A redid it');

  // B strokes over A's stroke: A's undo is refused, naming B
  await drag(pageB, ...upper, 30);
  await settle(pageB, 'page B, over A\'s stroke');
  await parkMouse(pageB);
  const over = await stats(pageB);
  await waitFor(pageA, (seq) => sculptTest.seq() >= seq, over.seq, 'page A at page B\'s seq');
  await pageA.keyboard.press('Control+z');
  const named = `bob (participant ${bId})`;
  await waitFor(pageA, (name) => {
    const t = document.querySelector('#toast');
    return t && !t.hidden && t.textContent.includes(name);
  }, named, `page A shows the refusal naming "${named}"`);
  const message = await pageA.textContent('#toast');
  check(/changed that region since/.test(message), `the message says what happened: "${message}"`);
  await pageA.waitForTimeout(500);
  const now = await stats(pageA);
  check(now.seq === over.seq && now.hash === over.hash, 'the refused undo changed nothing');
  check(errors.length === 0, `no page errors${errors.length ? `: ${errors.join('; ')}` : ''}`);
}

main().then(async () => {
  clearTimeout(deadline);
  await browser?.close();
  await stopServer();
  rmSync(dataDir, { recursive: true, force: true });
  log('PASS');
  process.exit(0);
}, async (err) => {
  clearTimeout(deadline);
  console.error(`[e2e] FAIL: ${err instanceof CheckFailed ? err.message : err.stack}`);
  if (serverLog) console.error(`--- server log ---\n${serverLog.slice(-4000)}`);
  await browser?.close().catch(() => {});
  await stopServer();
  rmSync(dataDir, { recursive: true, force: true });
  process.exit(1);
});
