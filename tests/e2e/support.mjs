// Shared helpers of the browser tests (tests/e2e/*_test.mjs): the command line and the
// skip rules, the real sculpt-server on free ports, Chromium's launch options, and the page
// helpers (bounded waits, canvas pixels, mouse drags).
//
//   import { setup, Server, launch, waitFor, pixels, difference, drag, ... } from './support.mjs';
//   const env = setup('dense_test');             // exits 77 (skipped) or 2 (usage) itself
//   const server = new Server(env);  const port = await server.start();
//   const browser = await launch(env);
//   const { page } = await openSession(browser, server.origin(), await server.create('t', 'icosphere:3'), { name: 'ada' });
//   ...
//   await server.stop();  server.cleanup();
//
// Every wait is bounded in time; a failed check throws CheckFailed (exit status 1 in the
// tests' main), anything missing to run a test exits 77 (ctest: skipped) unless
// SCULPT_E2E_REQUIRED=1 (CI), which makes it 2.

import { execFileSync, spawn } from 'node:child_process';
import { existsSync, mkdtempSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

export const repo = resolve(dirname(fileURLToPath(import.meta.url)), '../..');
const t0 = Date.now();

// --- the command line ---------------------------------------------------------------
// `--name VALUE`, else the environment's SCULPT_E2E_NAME, else `fallback`.
export function arg(name, fallback) {
  const i = process.argv.indexOf(`--${name}`);
  if (i >= 0 && i + 1 < process.argv.length) return process.argv[i + 1];
  return process.env[`SCULPT_E2E_${name.toUpperCase().replace(/-/g, '_')}`] ?? fallback;
}
export const flag = (name) => process.argv.includes(`--${name}`);

// Seconds since the test started.
export const elapsed = () => (Date.now() - t0) / 1000;

export function log(msg) {
  console.log(`[e2e ${elapsed().toFixed(1)}s] ${msg}`);
}

export class CheckFailed extends Error {}
export function check(cond, what) {
  if (!cond) throw new CheckFailed(what);
  log(`ok: ${what}`);
}

// The test's environment from its command line (--server, --web-dir, --chromium, --headed,
// --tls): exits 2 on bad usage and 77 when chromium, the built page, web/node_modules or a
// Node.js that playwright-core runs on is missing (unless SCULPT_E2E_REQUIRED=1).
export function setup(script, extraUsage = '') {
  const usage = (why) => {
    console.error(`${script}: ${why}\nusage: node tests/e2e/${script}.mjs --server PATH [--web-dir DIR] [--chromium PATH] [--tls] [--headed]${extraUsage}`);
    process.exit(2);
  };
  const missing = (why) => {
    if (process.env.SCULPT_E2E_REQUIRED === '1') usage(why);
    console.log(`${script}: skipped: ${why}`);
    process.exit(77);
  };
  const env = {
    script,
    serverBin: arg('server', ''),
    webDir: resolve(arg('web-dir', join(repo, 'web/dist'))),
    chromiumPath: arg('chromium', '/usr/bin/chromium'),
    headed: flag('headed'),
    tls: flag('tls'),
  };
  if (!env.serverBin || !existsSync(env.serverBin)) usage(`no server binary at '${env.serverBin}'`);
  if (!existsSync(join(env.webDir, 'index.html'))) missing(`no built page in ${env.webDir}: run \`cd web && npm ci && npm run build\``);
  if (!existsSync(env.chromiumPath)) missing(`no chromium at ${env.chromiumPath}: apt-get install chromium`);
  if (!existsSync(join(repo, 'web/node_modules/playwright-core'))) missing('no web/node_modules: run `cd web && npm ci`');
  if (Number(process.versions.node.split('.')[0]) < 20) missing(`playwright-core needs Node.js >= 20, this is ${process.versions.node}`);
  return env;
}

// --- the server ---------------------------------------------------------------------
// The real sculpt-server on 127.0.0.1 with a temp data dir and the built page; with
// env.tls a self-signed certificate for localhost (made with openssl).
export class Server {
  constructor(env, extraArgs = []) {
    this.env = env;
    this.extraArgs = extraArgs;
    this.dataDir = mkdtempSync(join(tmpdir(), `sculpt-${env.script}-`));
    this.process = null;
    this.log = '';
    this.tlsArgs = [];
    if (env.tls) {
      const cert = join(this.dataDir, 'server.crt');
      const key = join(this.dataDir, 'server.key');
      execFileSync('openssl', ['req', '-x509', '-newkey', 'rsa:2048', '-nodes', '-days', '1', '-subj', '/CN=localhost',
        '-addext', 'subjectAltName=DNS:localhost,IP:127.0.0.1', '-keyout', key, '-out', cert], { stdio: 'ignore' });
      this.tlsArgs.push('--tls-cert', cert, '--tls-key', key);
    }
  }

  // note: the certificate names localhost, so that is the page's origin over TLS
  origin(port = this.port) {
    return this.env.tls ? `https://localhost:${port}` : `http://127.0.0.1:${port}`;
  }

  // Starts it (on `httpPort`, 0: a free one); resolves to its HTTP port once it listens
  // (20 s at most).
  start(httpPort = 0) {
    this.log = '';
    return new Promise((resolveStart, reject) => {
      const child = spawn(this.env.serverBin, ['serve', '--bind', '127.0.0.1', '--grpc-port', '0', '--http-port', String(httpPort),
        '--data-dir', join(this.dataDir, 'data'), '--web-dir', this.env.webDir, ...this.tlsArgs,
        // note: under the sanitizers every dab takes ~10x longer and the default engine budget
        // would refuse the drags; the budgets have their own tests (HostileBudget)
        '--max-engine-ms-per-second', '100000', ...this.extraArgs], { stdio: ['ignore', 'ignore', 'pipe'] });
      this.process = child;
      const timer = setTimeout(() => reject(new Error(`server did not listen within 20 s:\n${this.log}`)), 20_000);
      child.stderr.setEncoding('utf8');
      child.stderr.on('data', (chunk) => {
        this.log += chunk;
        const m = this.log.match(/msg=listening .*http=127\.0\.0\.1:(\d+)/);
        if (m) {
          clearTimeout(timer);
          this.port = Number(m[1]);
          resolveStart(this.port);
        }
      });
      child.on('exit', (code, signal) => {
        clearTimeout(timer);
        reject(new Error(`server exited (${code ?? signal}) before listening:\n${this.log}`));
      });
    });
  }

  // SIGTERM, SIGKILL after 10 s; the exit status (null when it had to be killed).
  async stop() {
    const child = this.process;
    if (!child) return null;
    if (child.exitCode !== null || child.signalCode !== null) return child.exitCode;
    const exited = new Promise((r) => child.once('exit', (code) => r(code)));
    child.kill('SIGTERM');
    const timer = setTimeout(() => child.kill('SIGKILL'), 10_000);
    const code = await exited;
    clearTimeout(timer);
    return code;
  }

  kill() {
    if (this.process) this.process.kill('SIGKILL');
  }

  tail(lines = 30) {
    return this.log.split('\n').slice(-lines).join('\n');
  }

  cleanup() {
    rmSync(this.dataDir, { recursive: true, force: true });
  }

  // POST /api/sessions (at `base`: this server, or a proxy in front of it): the new
  // SessionInfo (with its editor_key).
  async create(name, primitive, base = this.origin()) {
    const res = await fetch(`${base}/api/sessions`, {
      method: 'POST', headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify({ name, base: { primitive } }),
    });
    if (res.status !== 201) throw new CheckFailed(`creating a session on ${primitive}: HTTP ${res.status} ${await res.text()}`);
    return res.json();
  }
}

// --- the browser --------------------------------------------------------------------
// note: software GL (SwiftShader) for WebGL in a headless machine without a GPU
export function launchOptions(env) {
  return {
    executablePath: env.chromiumPath,
    headless: !env.headed,
    args: [...(env.headed ? [] : ['--headless']), '--no-sandbox', '--disable-gpu', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  };
}

// Debian's chromium driven by web/node_modules/playwright-core.
export function launch(env) {
  const { chromium } = createRequire(join(repo, 'web/package.json'))('playwright-core');
  return chromium.launch(launchOptions(env));
}

// A total deadline for the test: past it the test fails (exit 1) after `onExpire`.
export function deadline(ms, onExpire) {
  const timer = setTimeout(() => {
    console.error(`[e2e] FAIL: the whole test took longer than ${ms / 1000} s`);
    onExpire();
    process.exit(1);
  }, ms);
  return () => clearTimeout(timer);
}

// Runs the script's `main` and exits: 0 when it returns (logging `passed()`), 1 when it throws
// (the failure and the server's log tail). Whatever happens, first `cleanup`, the browser
// (`browser()`, null before launch) closed, the server stopped and its files removed, and the
// deadline cancelled.
export async function runAndExit(main, { server, browser, cancel, cleanup = () => {}, label = 'e2e', passed = () => 'PASS', tailLines } = {}) {
  let status = 0;
  try {
    await main();
    log(passed());
  } catch (err) {
    status = 1;
    console.error(`[${label}] FAIL: ${err instanceof CheckFailed ? err.message : err.stack || err}`);
    if (server.log) console.error(`--- server log (tail) ---\n${server.tail(tailLines)}`);
  } finally {
    cleanup();
    const b = browser();
    if (b) await b.close().catch(() => {});
    await server.stop();
    server.cleanup();
    cancel();
  }
  process.exit(status);
}

// --- page helpers -------------------------------------------------------------------
export async function waitFor(page, fn, fnArg, what, timeout = 20_000) {
  try {
    await page.waitForFunction(fn, fnArg, { timeout, polling: 100 });
  } catch (err) {
    const state = await page.evaluate(() => window.sculptTest && ({
      faces: sculptTest.faces(), seq: sculptTest.seq(), state: sculptTest.state(),
      pending: sculptTest.pendingDabs(), error: sculptTest.lastError() })).catch(() => null);
    throw new CheckFailed(`timed out (${timeout} ms) waiting for ${what}; page: ${JSON.stringify(state)}`);
  }
}

// The page joined its session and drew it.
export function joined(page, what, timeout = 20_000) {
  return waitFor(page, () => window.sculptTest && sculptTest.connected() && sculptTest.faces() > 0 && sculptTest.drawn(), null, what, timeout);
}

// The link of session `info` (a SessionInfo) on `base` with its editor key, and `&name=NAME`
// when a name is given (without one the page uses the name its browser kept).
export function sessionLink(base, info, name = '') {
  return `${base}/?session=${info.session_id}&key=${info.editor_key}${name ? `&name=${encodeURIComponent(name)}` : ''}`;
}

// `page` opens session `info`'s editor link (sessionLink) and waits until it joined and drew
// the session (`timeout` ms at most).
export async function joinSession(page, base, info, { name = '', what = `${name || 'the page'} joined`, timeout = 20_000 } = {}) {
  await page.goto(sessionLink(base, info, name), { timeout: 20_000 });
  await joined(page, what, timeout);
}

// A new browser context (`contextOptions`) with one page joined to session `info` as
// joinSession does; the page's errors are pushed to `errors` (when given), prefixed with
// `label` (the name unless given). Resolves to { context, page }.
export async function openSession(browser, base, info, { contextOptions = {}, errors = null, label, ...join } = {}) {
  const context = await browser.newContext(contextOptions);
  const page = await context.newPage();
  const prefix = label ?? join.name ?? '';
  if (errors) page.on('pageerror', (e) => errors.push(prefix ? `${prefix}: ${e.message}` : e.message));
  await joinSession(page, base, info, join);
  return { context, page };
}

// The WebGL canvas (drawing buffer preserved) averaged down to 160x100 grey levels.
export function pixels(page) {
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
export function difference(a, b) {
  let n = 0;
  for (let i = 0; i < a.length; ++i) if (Math.abs(a[i] - b[i]) > 6) n += 1;
  return n / a.length;
}

export async function stats(page) {
  return page.evaluate(() => ({
    faces: sculptTest.faces(), seq: sculptTest.seq(), hash: sculptTest.hash(),
    domFaces: Number(document.querySelector('#faces').textContent),
  }));
}

// The model's centre and screen radius: { cx, cy, r } in client pixels.
export function modelOnScreen(page) {
  return page.evaluate(() => {
    const [x, y, z] = sculptTest.target();
    const c = sculptTest.project(x, y, z);
    const r = sculptTest.project(x + sculptTest.scale(), y, z);
    return { cx: c.x, cy: c.y, r: Math.hypot(r.x - c.x, r.y - c.y) };
  });
}

// A left-button drag across the model, from and to fractions of its screen radius.
export async function drag(page, from, to, steps = 40) {
  const p = await modelOnScreen(page);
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

// Every dab sent came back in a delta (the page's seq is the server's).
export async function settle(page, what, timeout = 20_000) {
  await waitFor(page, () => sculptTest.dabsSent() > 0 && sculptTest.pendingDabs() === 0, null, `${what}: every dab echoed in a delta`, timeout);
}

// Moves the pointer off the canvas: no brush ring, no cursor in others' views.
export async function parkMouse(page) {
  const vp = page.viewportSize();
  await page.mouse.move(2, vp.height - 2);
  await page.waitForTimeout(300);
}
