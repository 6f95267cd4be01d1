// End-to-end: dense meshes in the page. The real sculpt-server, sessions on icosphere:7
// (327,680 faces, 2,048 chunks) and icosphere:8 (1,310,720 faces), each opened in headless
// Chromium, and the figures of issue 16 item 4 printed:
//
//   node tests/e2e/dense_test.mjs --server build/release/server/sculpt-server [--web-dir web/dist] [--bases icosphere:7,icosphere:8]
//
// - first render: from the snapshot's bytes arriving to its first chunks drawn and to the
//   frame that drew all of it (decoding in the worker, packing into the buffers), and where
//   the main thread's time went (sculptTest.firstRender()); the load progress was shown
//   while it decoded;
// - draw calls per frame (renderer.info.render.calls), wireframe off and on: a few, however
//   many chunks (the per-chunk design made 2,048 and 4,096 at 327,680 faces);
// - JavaScript time per frame (performance.now() around the render loop's work), the median
//   over frames of the camera turning (requestAnimationFrame), wireframe off and on. Software
//   GL takes 0.3 to 1.5 s to draw each frame at 327,680 faces on this machine (several with
//   the wireframe or at 1.3 M), so ctest times --frames N (20) of them at the first base, a
//   sixth of that with the wireframe, a quarter at the others (there without the wireframe:
//   8 s a frame); --frames 100 for the full figures;
// - a stroke on the first base: the raycast finds the surface (SurfacePoint dabs), every
//   dab comes back, the prediction's cost per dab.
// Asserted with generous bounds (the machine is shared and software GL is slow): at most 64
// draw calls, a median under 12 ms per frame, all of it drawn within 10 s of the bytes per
// 327,680 faces.
// Exit status as browser_test.mjs (0, 1 failed, 2 usage, 77 skipped).

import {
  arg, check, deadline, drag, elapsed, joined, launch, log, parkMouse, runAndExit, Server, settle, setup,
} from './support.mjs';

// note: about 90 s on the shared machine, twice that when it is busiest (load 15 on 2 cores)
const TOTAL_TIMEOUT_MS = 280_000;
const env = setup('dense_test', ' [--bases icosphere:7,icosphere:8] [--frames N]');
const bases = arg('bases', 'icosphere:7,icosphere:8').split(',');
const pacedFrames = Number(arg('frames', '20'));
const viewport = { width: 480, height: 360 };
const server = new Server(env, ['--max-faces', '8000000']);

const median = (xs) => {
  const s = [...xs].sort((a, b) => a - b);
  return s.length ? s[Math.floor(s.length / 2)] : NaN;
};

// JavaScript ms per frame over `n` frames of the camera turning (after 2 to warm up)
function frameTimes(page, n) {
  return page.evaluate(async (count) => {
    const frame = () => new Promise((r) => requestAnimationFrame(r));
    for (let i = 0; i < count + 2; ++i) {
      sculptTest.orbit(0.01);
      await frame();
    }
    await frame();
    return { times: sculptTest.frameTimes(count), calls: sculptTest.drawCalls() };
  }, n);
}

let browser = null;
const cancelDeadline = deadline(TOTAL_TIMEOUT_MS, () => server.kill());

async function main() {
  await server.start();
  const base = server.origin();
  browser = await launch(env);
  const errors = [];
  const figures = [];
  for (const primitive of bases) {
    let t = Date.now();
    const info = await server.create(`dense ${primitive}`, primitive);
    log(`${primitive}: session of ${info.faces} faces created in ${Date.now() - t} ms`);
    const context = await browser.newContext({ viewport });
    const page = await context.newPage();
    page.on('pageerror', (e) => errors.push(`${primitive}: ${e.message}`));
    t = Date.now();
    await page.goto(`${base}/?session=${info.session_id}&key=${info.editor_key}&name=dense`, { timeout: 20_000 });
    await joined(page, `${primitive}: joined and drawn`, 60_000);
    await page.addStyleTag({ content: '#panel { display: none !important; }' });
    const load = await page.evaluate(() => ({ ...sculptTest.firstRender(), steps: sculptTest.loadSteps(), chunks: sculptTest.chunks(), faces: sculptTest.faces() }));
    log(`${primitive}: ${load.faces} faces in ${load.chunks} chunks (${(load.bytes / 1048576).toFixed(1)} MiB of Draco); from the snapshot's bytes: ` +
      `first chunks in the buffers ${load.firstChunkMs.toFixed(0)} ms, all of it decoded and packed ${load.appliedMs.toFixed(0)} ms ` +
      `(the workers' decoding ${load.workerMs.toFixed(0)} ms in all), drawn ${load.drawnMs.toFixed(0)} ms (target under 1000 ms at 327,680 faces; busy machine, software GL); ` +
      `on the main thread: parsing the message ${load.parseMs.toFixed(0)} ms, posting it to the workers ${load.postMs.toFixed(0)} ms, ` +
      `applying their answers ${load.mainMs.toFixed(0)} ms, the frame that drew it ${load.frameMs.toFixed(0)} ms of JavaScript; ` +
      `page open to drawn ${Date.now() - t} ms`);
    check(load.faces === info.faces, `${primitive}: the page holds the session's ${info.faces} faces`);
    check(load.steps >= 2, `${primitive}: the load progress was shown while it decoded (${load.steps} updates)`);
    // note: generous (10 s per 327,680 faces): the machine is shared; the figure is printed
    const boundMs = 10_000 * Math.max(1, load.faces / 327_680);
    check(load.drawnMs < boundMs, `${primitive}: drawn within ${(boundMs / 1000).toFixed(0)} s of the bytes arriving (${load.drawnMs.toFixed(0)} ms)`);

    const first = primitive === bases[0];
    const n = first ? pacedFrames : Math.max(3, Math.ceil(pacedFrames / 4));
    let t1 = Date.now();
    const plain = await frameTimes(page, n);
    const wallMs = (Date.now() - t1) / (n + 3);
    let wire = { times: [NaN], calls: 0 };
    let wireWallMs = NaN;
    if (first) {
      await page.evaluate(() => sculptTest.wireframe(true));
      t1 = Date.now();
      wire = await frameTimes(page, Math.max(3, Math.ceil(pacedFrames / 6)));
      wireWallMs = (Date.now() - t1) / (wire.times.length + 3);
      await page.evaluate(() => sculptTest.wireframe(false));
    }
    const f = {
      primitive, faces: load.faces, chunks: load.chunks, appliedMs: load.appliedMs, drawnMs: load.drawnMs,
      calls: plain.calls, wireCalls: wire.calls, frameMs: median(plain.times), wireFrameMs: median(wire.times),
      frames: plain.times.length, wireFrames: wire.times.length, wallMs, wireWallMs,
    };
    const wired = (text) => (first ? ` (${text} with the wireframe)` : ' (the wireframe not timed here)');
    log(`${primitive}: ${f.calls} draw calls per frame${wired(f.wireCalls)}; JavaScript per frame, median of ${f.frames}: ` +
      `${f.frameMs.toFixed(2)} ms${wired(`of ${f.wireFrames}: ${f.wireFrameMs.toFixed(2)} ms`)}; target at most 4 ms. ` +
      `A frame every ${wallMs.toFixed(0)} ms${wired(`${wireWallMs.toFixed(0)} ms`)}: software GL on a busy machine`);
    check(f.calls <= 64 && (!first || f.wireCalls <= 64), `${primitive}: at most 64 draw calls for ${f.chunks} chunks (${f.calls}, ${f.wireCalls} with the wireframe)`);
    check(f.frameMs < 12 && (!first || f.wireFrameMs < 12), `${primitive}: median JavaScript time per frame under 12 ms (${f.frameMs.toFixed(2)} ms, ${f.wireFrameMs.toFixed(2)} ms)`);
    if (!first) {
      figures.push(f);
      await context.close();
      continue;
    }

    // a stroke: the raycast on the packed buffers finds the surface, the dabs come back
    t = Date.now();
    await drag(page, [-0.4, 0.0], [0.3, 0.1], 8);
    await settle(page, `${primitive} stroke`, 60_000);
    await parkMouse(page);
    const s = await page.evaluate(() => ({ dabs: sculptTest.dabsSent(), faces: sculptTest.faces(), predict: sculptTest.prediction() }));
    log(`${primitive}: a stroke of ${s.dabs} dabs, all echoed in ${Date.now() - t} ms; prediction of the newest dab ${s.predict.predictMs.toFixed(2)} ms (busy machine)`);
    check(s.dabs >= 3, `${primitive}: the stroke's dabs found the surface (${s.dabs} dabs)`);
    f.predictMs = s.predict.predictMs;
    figures.push(f);
    await context.close();
  }
  console.log(`dense figures: ${JSON.stringify(figures)}`);
  check(errors.length === 0, `no page errors${errors.length ? `: ${errors.join('; ')}` : ''}`);
}

await runAndExit(main, { server, browser: () => browser, cancel: cancelDeadline, passed: () => `PASS in ${elapsed().toFixed(1)} s` });
