// End-to-end: local prediction of dabs over a slow network. The real sculpt-server, a
// delaying TCP proxy in front of it (100 ms each way, so a dab's delta comes 200 ms or more
// after the dab), and two pages in headless Chromium through the proxy: A predicts (the
// default), B does not (?predict=0), the reference.
//
//   node tests/e2e/predict_test.mjs --server build/release/server/sculpt-server [--web-dir web/dist]
//
// 1. both pages join a session on icosphere:5 through the proxy;
// 2. the same frame: A presses the mouse on the model, then one pointer move; the canvas
//    read in the first animation frame after the move shows the surface under the pointer
//    changed, while the move's dabs are still unanswered (no delta can have come back);
//    B, doing the same, shows no change in that frame (it waits for the server);
// 3. a stroke with each tool that moves vertices (Draw, Clay, Crease, Inflate, Flatten,
//    Pinch, Smooth, Grab, Snake hook; Draw again with X symmetry): once every dab is
//    echoed, what A draws is the server's geometry (the drawn positions hash equals the
//    server geometry's), A's and B's chunk bytes are equal and their canvases match;
//    per tool the predicted positions' distance to the server's new surface (mean, max)
//    is printed beside the jump without prediction (the old positions' distance), and for
//    Draw the prediction is closer than no prediction.
// Every wait is bounded; the server is stopped whatever happens. Exit status as
// browser_test.mjs (0, 1 failed, 2 usage, 77 skipped).

import net from 'node:net';
import {
  check, deadline, difference, elapsed, joined, launch, log, modelOnScreen, parkMouse, pixels, runAndExit, Server, settle, setup, stats, waitFor,
} from './support.mjs';

// note: about 110 s on the shared machine, twice that when it is busiest (load 15 on 2 cores)
const TOTAL_TIMEOUT_MS = 280_000;
const DELAY_MS = 100;  // each way
const env = setup('predict_test');
const viewport = { width: 640, height: 480 };
const server = new Server(env);

// A TCP proxy on a free loopback port that holds every chunk of bytes DELAY_MS before
// passing it on, both ways (HTTP and the WebSocket alike).
function delayingProxy(targetPort) {
  const sockets = new Set();
  const proxy = net.createServer((client) => {
    const upstream = net.connect(targetPort, '127.0.0.1');
    for (const s of [client, upstream]) {
      sockets.add(s);
      s.on('close', () => sockets.delete(s));
      s.on('error', () => { client.destroy(); upstream.destroy(); });
    }
    const pipe = (from, to) => {
      from.on('data', (d) => setTimeout(() => { if (!to.destroyed) to.write(d); }, DELAY_MS));
      from.on('end', () => setTimeout(() => to.end(), DELAY_MS));
    };
    pipe(client, upstream);
    pipe(upstream, client);
  });
  return new Promise((resolveListen) => proxy.listen(0, '127.0.0.1', () => resolveListen({
    port: proxy.address().port,
    close: () => { for (const s of sockets) s.destroy(); proxy.close(); },
  })));
}

// In the page: press at (x0, y0) is done; dispatch one pointer move to (x1, y1) and read the
// canvas patch under the pointer in the first animation frame after it (the viewer's loop
// renders before this callback: it asked for its frame earlier).
function sameFrame(page, at) {
  return page.evaluate(async ({ x0, y0, x1, y1, patch }) => {
    const canvas = document.querySelector('#view');
    const rect = canvas.getBoundingClientRect();
    const sx = canvas.width / rect.width;
    const read = () => {
      const c = document.createElement('canvas');
      c.width = c.height = 24;
      const g = c.getContext('2d');
      const cx = ((x0 + x1) / 2 - rect.left) * sx;
      const cy = ((y0 + y1) / 2 - rect.top) * sx;
      g.drawImage(canvas, cx - patch * sx, cy - patch * sx, 2 * patch * sx, 2 * patch * sx, 0, 0, 24, 24);
      const d = g.getImageData(0, 0, 24, 24).data;
      const out = [];
      for (let i = 0; i < d.length; i += 4) out.push((d[i] + d[i + 1] + d[i + 2]) / 3);
      return out;
    };
    const frame = () => new Promise((r) => requestAnimationFrame(r));
    await frame();
    await frame();
    const before = read();
    const frames0 = sculptTest.frames();
    const dabs0 = sculptTest.dabsSent();
    const t0 = performance.now();
    canvas.dispatchEvent(new PointerEvent('pointermove', {
      bubbles: true, pointerId: 1, pointerType: 'mouse', isPrimary: true, buttons: 1, clientX: x1, clientY: y1,
    }));
    const sent = sculptTest.dabsSent() - dabs0;
    await frame();
    const after = read();
    let changed = 0;
    let sum = 0;
    for (let i = 0; i < before.length; ++i) {
      const d = Math.abs(before[i] - after[i]);
      sum += d;
      if (d > 6) changed += 1;
    }
    return {
      sent, changed: changed / before.length, meanDiff: sum / before.length, frames: sculptTest.frames() - frames0,
      ms: performance.now() - t0, pending: sculptTest.pendingDabs(),
    };
  }, at);
}

// the brush panel's values, set in the page (the panel is hidden: the model takes the window)
async function setBrush(page, tool, values) {
  await page.evaluate(([label, v]) => {
    const select = document.querySelector('#tool');
    select.value = [...select.options].find((o) => o.textContent === label).value;
    for (const [sel, value] of Object.entries(v)) {
      const e = document.querySelector(sel);
      if (e.type === 'checkbox') e.checked = value; else e.value = value;
      e.dispatchEvent(new Event('input', { bubbles: true }));
    }
    select.dispatchEvent(new Event('input', { bubbles: true }));
  }, [tool, values]);
}

// a drag with the real mouse, from and to fractions of the model's screen radius
async function stroke(page, from, to, steps) {
  const p = await modelOnScreen(page);
  const at = ([fx, fy]) => [p.cx + fx * p.r, p.cy + fy * p.r];
  const [x0, y0] = at(from);
  const [x1, y1] = at(to);
  await page.mouse.move(x0, y0);
  await page.mouse.down();
  for (let i = 1; i <= steps; ++i) {
    await page.mouse.move(x0 + ((x1 - x0) * i) / steps, y0 + ((y1 - y0) * i) / steps);
    await page.waitForTimeout(20);
  }
  await page.mouse.up();
}

let browser = null;
let proxy = null;
const cancelDeadline = deadline(TOTAL_TIMEOUT_MS, () => server.kill());

async function main() {
  const port = await server.start();
  proxy = await delayingProxy(port);
  const base = `http://127.0.0.1:${proxy.port}`;
  log(`server on :${port}, the delaying proxy (${DELAY_MS} ms each way) on :${proxy.port}`);
  const info = await server.create('predict', 'icosphere:5', base);
  const link = `${base}/?session=${info.session_id}&key=${info.editor_key}`;

  browser = await launch(env);
  const errors = [];
  const open = async (name, query) => {
    const context = await browser.newContext({ viewport });
    const page = await context.newPage();
    page.on('pageerror', (e) => errors.push(`${name}: ${e.message}`));
    await page.goto(`${link}&name=${name}${query}`, { timeout: 20_000 });
    await joined(page, `page ${name} joined through the proxy`);
    // note: a small window: the panel would cover a third of the model
    await page.addStyleTag({ content: '#panel { display: none !important; }' });
    return page;
  };
  const a = await open('alice', '');
  const b = await open('bob', '&predict=0');
  check(await a.evaluate(() => sculptTest.prediction() !== null) && await b.evaluate(() => sculptTest.prediction() === null),
    'page A predicts, page B (?predict=0) does not');
  for (const page of [a, b]) await setBrush(page, 'Draw', { '#strength': '100', '#radius': '700', '#mirror-x': false });

  // 2. the same frame
  const frameCheck = async (page, name) => {
    const p = await modelOnScreen(page);
    const radiusPx = await page.evaluate(() => {
      const [x, y, z] = sculptTest.target();
      const c = sculptTest.project(x, y, z);
      const e = sculptTest.project(x + sculptTest.brushRadius(), y, z);
      return Math.hypot(e.x - c.x, e.y - c.y);
    });
    const x0 = p.cx - 0.3 * p.r;
    const y0 = p.cy - 0.1 * p.r;
    await page.mouse.move(x0, y0);
    await page.mouse.down();
    // the press's own dab answered first: from here on only the move's dabs are in flight
    await settle(page, `${name}: the press`);
    // note: a move of a third of the brush radius makes a dab (they are a quarter apart)
    const r = await sameFrame(page, { x0, y0, x1: x0 + radiusPx / 3, y1: y0, patch: radiusPx * 0.35 });
    await page.mouse.up();
    log(`${name}: ${r.sent} dab(s) sent by the move; the first frame after it (${r.frames} rendered, ${r.ms.toFixed(0)} ms later): ` +
      `${(r.changed * 100).toFixed(0)}% of the patch under the pointer changed (mean |diff| ${r.meanDiff.toFixed(1)} grey levels), ${r.pending} dab(s) unanswered`);
    return r;
  };
  const fa = await frameCheck(a, 'page A (predicting)');
  check(fa.sent >= 1 && fa.frames >= 1, `the move sent a dab and a frame was rendered after it (${fa.sent} dabs, ${fa.frames} frames)`);
  check(fa.pending >= fa.sent, `no delta for the move's dabs had come back when the frame was read (${fa.pending} unanswered, ${fa.ms.toFixed(0)} ms after the move; the round trip is ${2 * DELAY_MS} ms and more)`);
  check(fa.changed > 0.03 && fa.meanDiff > 1, `page A: the surface under the pointer changed in the first frame after the move (${(fa.changed * 100).toFixed(0)}% of the patch)`);
  const fb = await frameCheck(b, 'page B (not predicting)');
  check(fb.sent >= 1 && fb.changed < fa.changed / 3, `page B, without prediction, shows (almost) nothing in that frame (${(fb.changed * 100).toFixed(0)}% of the patch)`);
  await settle(a, 'page A');
  await settle(b, 'page B');

  // 3. every tool: after the echoes, what A draws is the server's geometry
  const tools = [
    ['Draw', { '#strength': '100', '#radius': '640' }, [-0.5, 0.35], [0.4, 0.4]],
    ['Clay', { '#strength': '80' }, [-0.4, -0.45], [0.3, -0.4]],
    ['Crease', { '#strength': '70' }, [-0.5, 0.05], [0.1, 0.1]],
    ['Inflate', { '#strength': '50' }, [0.1, -0.2], [0.5, 0.0]],
    ['Flatten', { '#strength': '80' }, [-0.4, 0.35], [0.2, 0.4]],
    ['Pinch', { '#strength': '60' }, [-0.3, -0.4], [0.2, -0.45]],
    ['Smooth', { '#strength': '80' }, [-0.5, 0.1], [0.3, 0.15]],
    ['Grab', { '#strength': '60' }, [0.0, 0.2], [0.25, 0.35]],
    ['Snake hook', { '#strength': '60' }, [0.2, -0.1], [0.45, -0.25]],
    ['Draw', { '#strength': '80', '#mirror-x': true }, [-0.6, -0.2], [-0.2, -0.1]],
  ];
  const figures = [];
  let last = null;
  for (const [tool, values, from, to] of tools) {
    await setBrush(a, tool, values);
    await a.evaluate(() => sculptTest.measurePrediction());
    await stroke(a, from, to, 8);
    await settle(a, `${tool} stroke`);
    await parkMouse(a);
    await waitFor(a, () => sculptTest.prediction().pending === 0 && sculptTest.drawn(), null, `${tool}: nothing predicted is pending`);
    const p = await a.evaluate(() => sculptTest.prediction());
    const f = { tool: tool + (values['#mirror-x'] ? ' (X symmetry)' : ''), ...p };
    figures.push(f);
    log(`${f.tool}: ${f.dabs} dabs predicted and echoed, ${f.vertices} moved vertices sampled; their distance to the server's surface ` +
      `(model radius 1): predicted mean ${f.mean.toExponential(2)} max ${f.max.toExponential(2)}, ` +
      `not predicted mean ${f.meanUnpredicted.toExponential(2)} max ${f.maxUnpredicted.toExponential(2)} (mean predicted move ${f.meanMoved.toExponential(2)})`);
    const drawnHash = await a.evaluate(() => sculptTest.drawnHash());
    const serverHash = await a.evaluate(() => sculptTest.serverHash());
    check(drawnHash === serverHash, `${f.tool}: page A draws the server's geometry once every dab is echoed (positions hash ${drawnHash})`);
    last = await stats(a);
  }
  const draw = figures[0];
  check(draw.vertices > 0 && draw.mean < 0.5 * draw.meanUnpredicted,
    `Draw: the prediction is closer to the server's result than no prediction (mean ${draw.mean.toExponential(2)} vs ${draw.meanUnpredicted.toExponential(2)})`);

  // B, which never predicted, holds and draws the same
  await waitFor(b, (seq) => sculptTest.seq() === seq && sculptTest.drawn(), last.seq, `page B at seq ${last.seq}`);
  await parkMouse(b);
  // note: symmetry off on A, whose last stroke mirrored: its mirror rings and the faint
  // symmetry plane are not the mesh
  await setBrush(a, 'Draw', { '#mirror-x': false });
  await parkMouse(a);
  const sb = await stats(b);
  check(sb.hash === last.hash, `pages A and B hold the same chunk bytes (hash ${sb.hash})`);
  check(await b.evaluate(() => sculptTest.drawnHash()) === await a.evaluate(() => sculptTest.drawnHash()), 'pages A and B draw the same positions');
  const ia = await pixels(a);
  const ib = await pixels(b);
  const d = difference(ia, ib);
  check(d < 0.01, `page A's canvas matches page B's (${(d * 100).toFixed(2)}% of cells differ)`);
  const cost = await a.evaluate(() => sculptTest.prediction().predictMs);
  log(`prediction cost of the newest dab on page A: ${cost.toFixed(2)} ms (busy machine)`);
  check(errors.length === 0, `no page errors${errors.length ? `: ${errors.join('; ')}` : ''}`);
}

await runAndExit(main, {
  server, browser: () => browser, cancel: cancelDeadline, passed: () => `PASS in ${elapsed().toFixed(1)} s`,
  cleanup: () => { if (proxy) proxy.close(); },
});
