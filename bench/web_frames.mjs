// The page's cost on a dense session, for two builds of the page in one run (so the
// figures are a ratio on the same busy machine): each build is served by its own
// sculpt-server, opens a session on the same base, and is measured from outside the page
// (an init script), so any build of the page can be measured, old or new:
//
//   node bench/web_frames.mjs --server build/release/server/sculpt-server \
//        --web-dir web/dist --other-web-dir OLD/web/dist [--base icosphere:7] [--frames 20] [--runs 1]
//
// --runs N measures the builds N times, alternating (A B A B ...: the machine's load changes
// by the minute), and prints the medians and ranges of the runs.
//
// - first render: from the arrival of the snapshot (the first WebSocket message above
//   100 KB) to the end of the first animation frame after it that drew the mesh;
// - draw calls per frame (renderer.info where the page reports it, sculptTest.drawCalls();
//   a build without it draws one mesh per chunk: its chunk count);
// - JavaScript per frame: the time of each animation frame callback that rendered (the
//   page's sculptTest.frames() grew), the median over --frames frames while a right drag
//   turns the camera.
// Prints one line per build and the ratios. (An old build of the page: `git archive
// 1d518c8 web proto | tar -x -C DIR`, link web/node_modules into DIR/web, `node
// DIR/web/scripts/build.mjs`.)

import { arg, joined, launch, log, Server, setup } from '../tests/e2e/support.mjs';

const env = setup('web_frames', ' --other-web-dir DIR [--base icosphere:7] [--frames 20] [--runs 1]');
const builds = [env.webDir, arg('other-web-dir', '')].filter(Boolean);
const base = arg('base', 'icosphere:7');
const frames = Number(arg('frames', '20'));
const runs = Math.max(1, Number(arg('runs', '1')));
const viewport = { width: 480, height: 360 };

// runs in the page before its own scripts
function probe() {
  const P = { frames: [], arrived: 0, firstDraw: 0 };
  window.__probe = P;
  const rendered = () => (window.sculptTest ? window.sculptTest.frames() : 0);
  const raf = window.requestAnimationFrame.bind(window);
  window.requestAnimationFrame = (cb) => raf((t) => {
    const f0 = rendered();
    const t0 = performance.now();
    cb(t);
    const t1 = performance.now();
    if (rendered() === f0) return;
    P.frames.push(t1 - t0);
    if (P.arrived && !P.firstDraw && window.sculptTest.faces() > 0) P.firstDraw = t1;
  });
  const d = Object.getOwnPropertyDescriptor(WebSocket.prototype, 'onmessage');
  Object.defineProperty(WebSocket.prototype, 'onmessage', {
    get() { return d.get.call(this); },
    set(h) {
      d.set.call(this, (e) => {
        if (!P.arrived && e.data && e.data.byteLength > 100_000) P.arrived = performance.now();
        return h.call(this, e);
      });
    },
  });
}

const median = (xs) => [...xs].sort((a, b) => a - b)[Math.floor(xs.length / 2)];
const browser = await launch(env);
const results = [];
try {
  for (const webDir of Array.from({ length: runs }, () => builds).flat()) {
    const server = new Server({ ...env, webDir }, ['--max-faces', '8000000']);
    try {
      await server.start();
      const info = await server.create('frames', base);
      const context = await browser.newContext({ viewport });
      await context.addInitScript(probe);
      const page = await context.newPage();
      await page.goto(`${server.origin()}/?session=${info.session_id}&key=${info.editor_key}&name=probe`, { timeout: 20_000 });
      await joined(page, `${webDir}: joined and drawn`, 60_000);
      await page.addStyleTag({ content: '#panel { display: none !important; }' });
      const load = await page.evaluate(() => __probe.firstDraw - __probe.arrived);
      const n0 = await page.evaluate(() => __probe.frames.length);
      // a right drag turns the camera: one frame per pointer move at most
      // note: at the left edge, clear of the toolbar and the status overlay
      await page.mouse.move(20, viewport.height / 2);
      await page.mouse.down({ button: 'right' });
      const until = Date.now() + 120_000;
      let x = 20;
      while (Date.now() < until && (await page.evaluate(() => __probe.frames.length)) < n0 + frames + 2) {
        x += 2;
        await page.mouse.move(x, viewport.height / 2);
        await page.waitForTimeout(30);
      }
      await page.mouse.up({ button: 'right' });
      const f = (await page.evaluate(() => __probe.frames)).slice(n0 + 2, n0 + 2 + frames);
      const calls = await page.evaluate(() => (sculptTest.drawCalls ? sculptTest.drawCalls() : sculptTest.chunks()));
      const r = { webDir, faces: info.faces, loadMs: load, frameMs: median(f), calls, frames: f.length };
      results.push(r);
      log(`${webDir}: ${r.faces} faces: first render ${r.loadMs.toFixed(0)} ms after the snapshot arrived; ${r.calls} draw calls per frame; ` +
        `JavaScript per frame ${r.frameMs.toFixed(2)} ms (median of ${r.frames}; busy machine, software GL)`);
      await context.close();
    } finally {
      await server.stop();
      server.cleanup();
    }
  }
  const summary = builds.map((webDir) => {
    const mine = results.filter((r) => r.webDir === webDir);
    const of = (key) => ({ median: median(mine.map((r) => r[key])), min: Math.min(...mine.map((r) => r[key])), max: Math.max(...mine.map((r) => r[key])) });
    return { webDir, loadMs: of('loadMs'), frameMs: of('frameMs'), calls: median(mine.map((r) => r.calls)) };
  });
  if (runs > 1) {
    for (const b of summary) {
      log(`${b.webDir}: ${runs} runs: first render median ${b.loadMs.median.toFixed(0)} ms (${b.loadMs.min.toFixed(0)} to ${b.loadMs.max.toFixed(0)}); ` +
        `JavaScript per frame median ${b.frameMs.median.toFixed(2)} ms (${b.frameMs.min.toFixed(2)} to ${b.frameMs.max.toFixed(2)})`);
    }
  }
  if (summary.length === 2) {
    const [a, b] = summary;
    log(`ratios (${b.webDir} / ${a.webDir}${runs > 1 ? ', medians' : ''}): first render ${(b.loadMs.median / a.loadMs.median).toFixed(1)}x, draw calls ${(b.calls / a.calls).toFixed(0)}x, ` +
      `JavaScript per frame ${(b.frameMs.median / a.frameMs.median).toFixed(1)}x`);
  }
} finally {
  await browser.close();
}
