// End-to-end: the real sculpt-server and the real page in headless Chromium (Debian's
// `chromium`, driven by playwright-core from web/node_modules).
//
//   node tests/e2e/browser_test.mjs --server build/release/server/sculpt-server \
//        [--web-dir web/dist] [--chromium /usr/bin/chromium]
//
// 1. start the server on free ports with a temp data dir;
// 2. page A creates a session with the page's form: it lands on ?session=ID&key=KEY and
//    shows the editor and viewer links; it reads the face count, drags across the model
//    with the mouse: the face count grows, every dab comes back in a delta, the canvas
//    pixels change;
// 3. page B (its own browser context) opens the editor link: same seq, same face count,
//    the same chunk bytes (the page's hash) and a canvas that shows the stroke (close to
//    A's render, far from the unsculpted one); A sees B among the participants, labelled
//    "bob #ID";
// 4. B strokes, A shows it live; Ctrl+Z in B undoes it in A, Ctrl+Shift+Z redoes it;
// 5. page V: the link without its key is refused with a clear message; the viewer link
//    opens read-only (same chunk bytes, a notice, a drag sends nothing, Ctrl+Z undoes
//    nothing);
// 6. the server stops: the pages say so, reconnect when it is back, and resume;
// (The pictures in docs/ come from scripts/screenshots.mjs.)
// With --tls all of it runs over https and wss: the server gets a self-signed certificate
// for localhost (made with the openssl binary) and the browser is told to accept it.
// Every wait is bounded; the server is stopped (SIGTERM, then SIGKILL) whatever happens.
//
// Exit status 0 on success, 1 on a failed check, 2 on bad usage, 77 (ctest's "skipped")
// when chromium, the built page or web/node_modules is missing, unless
// SCULPT_E2E_REQUIRED=1 (CI), which makes that 2.

import {
  check, deadline, difference, drag, elapsed, flag, launch, log, parkMouse, pixels, runAndExit, Server, settle, setup, stats, waitFor,
} from './support.mjs';

const TOTAL_TIMEOUT_MS = 200_000;
const env = setup('browser_test');
const tls = flag('tls');
// note: software GL renders every frame on the CPU: a small window keeps the test quick
const viewport = { width: 960, height: 640 };
const contextOptions = { viewport, ignoreHTTPSErrors: tls };
const server = new Server(env);

// --- the test -----------------------------------------------------------------------
let browser = null;
const cancelDeadline = deadline(TOTAL_TIMEOUT_MS, () => server.kill());

async function main() {
  const port = await server.start();
  const base = server.origin(port);
  log(`server up on ${base} (data ${server.dataDir})`);

  browser = await launch(env);
  const contextA = await browser.newContext(contextOptions);
  const pageA = await contextA.newPage();
  const errors = [];
  pageA.on('pageerror', (e) => errors.push(`A: ${e.message}`));
  // the page's own create form (icosphere:4 is its default base): the editor link follows
  await pageA.goto(`${base}/?name=alice`, { timeout: 20_000 });
  await pageA.fill('#new-name', 'e2e');
  await pageA.click('#create-button');
  await pageA.waitForURL(/[?&]session=[^&]+&key=[A-Za-z0-9_-]{22,}/, { timeout: 20_000 });
  const url = new URL(pageA.url());
  const session = { session_id: url.searchParams.get('session'), faces: 5120 };
  const editorLink = await pageA.evaluate(() => sculptTest.editorLink());
  const viewerLink = await pageA.evaluate(() => sculptTest.viewerLink());
  check(new URL(editorLink).searchParams.get('key') === url.searchParams.get('key'), `the editor link carries the editor key (${editorLink})`);
  const viewerKey = new URL(viewerLink).searchParams.get('key');
  check(viewerKey && viewerKey !== url.searchParams.get('key'), 'the viewer link carries another key');
  check(await pageA.isVisible('#copy-editor-link') && await pageA.isVisible('#copy-viewer-link'), 'the page offers "copy editor link" and "copy viewer link"');
  log(`session ${session.session_id}`);
  await waitFor(pageA, () => window.sculptTest && sculptTest.connected() && sculptTest.faces() > 0 && sculptTest.drawn(), null, 'page A: joined, snapshot drawn');
  await parkMouse(pageA);
  const before = await stats(pageA);
  check(before.faces === session.faces, `page A shows the session's ${session.faces} faces (got ${before.faces})`);
  check(before.domFaces === before.faces, `#faces shows the face count (${before.domFaces})`);
  const imgBefore = await pixels(pageA);

  // a stroke across the model
  let t = Date.now();
  await drag(pageA, [-0.6, -0.15], [0.6, 0.2]);
  log(`drag took ${Date.now() - t} ms`);
  t = Date.now();
  await settle(pageA, 'page A');
  log(`settle took ${Date.now() - t} ms`);
  await parkMouse(pageA);
  await waitFor(pageA, () => Number(document.querySelector('#faces').textContent) === sculptTest.faces(), null, '#faces up to date');
  const after = await stats(pageA);
  const dabs = await pageA.evaluate(() => sculptTest.dabsSent());
  log(`stroke: ${dabs} dabs, faces ${before.faces} -> ${after.faces}, seq ${after.seq}, latency ${(await pageA.evaluate(() => sculptTest.latencyMs())).toFixed(0)} ms`);
  check(after.faces > before.faces, `the face count grew (${before.faces} -> ${after.faces})`);
  check(after.domFaces === after.faces, `#faces shows it (${after.domFaces})`);
  const imgAfter = await pixels(pageA);
  if (process.env.SCULPT_E2E_DEBUG) await pageA.screenshot({ path: '/tmp/e2e-after.png' });
  const changed = difference(imgBefore, imgAfter);
  check(changed > 0.002, `the canvas changed (${(changed * 100).toFixed(1)}% of cells)`);

  // a second participant on the same session, through the editor link
  const contextB = await browser.newContext(contextOptions);
  const pageB = await contextB.newPage();
  pageB.on('pageerror', (e) => errors.push(`B: ${e.message}`));
  await pageB.goto(`${editorLink}&name=bob`, { timeout: 20_000 });
  await waitFor(pageB, (seq) => window.sculptTest && sculptTest.connected() && sculptTest.seq() === seq && sculptTest.drawn(), after.seq, `page B at seq ${after.seq}`);
  const b = await stats(pageB);
  check(b.faces === after.faces, `page B shows page A's face count (${b.faces})`);
  check(b.hash === after.hash, `page B holds the same chunk bytes as page A (hash ${b.hash})`);
  await pageB.waitForTimeout(300);
  const imgB = await pixels(pageB);
  const vsFresh = difference(imgBefore, imgB);
  const vsA = difference(imgAfter, imgB);
  check(vsFresh > 0.002 && vsA < vsFresh / 4, `page B's canvas shows the stroke (${(vsFresh * 100).toFixed(1)}% off the unsculpted render, ${(vsA * 100).toFixed(2)}% off page A's)`);
  await waitFor(pageA, () => document.querySelector('#participants').textContent === '2', null, 'page A sees two participants');
  log('ok: page A sees page B in its presence');
  const bId = await pageB.evaluate(() => sculptTest.participantId());
  await waitFor(pageA, (label) => sculptTest.labels().includes(label), `bob #${bId}`, `page A labels page B "bob #${bId}"`);
  log(`ok: page A labels page B "bob #${bId}" (names are not identities)`);

  // B sculpts too: A gets it live
  await drag(pageB, [-0.2, 0.55], [0.3, -0.5], 30);
  await settle(pageB, 'page B');
  const bAfter = await stats(pageB);
  await waitFor(pageA, (seq) => sculptTest.seq() >= seq, bAfter.seq, `page A at page B's seq ${bAfter.seq}`);
  const a2 = await stats(pageA);
  check(a2.faces === bAfter.faces && a2.hash === bAfter.hash, `page A shows page B's stroke live (${a2.faces} faces, hash ${a2.hash})`);

  // undo (Ctrl+Z) in B undoes B's own stroke for both; redo (Ctrl+Shift+Z) brings it back
  // (undo is per participant: undo_test.mjs)
  await pageB.keyboard.press('Control+z');
  await waitFor(pageA, (faces) => sculptTest.faces() === faces, after.faces, 'undo: back to the first stroke in page A');
  await pageB.keyboard.press('Control+Shift+z');
  await waitFor(pageA, (faces) => sculptTest.faces() === faces, bAfter.faces, 'redo: page A shows B\'s stroke again');
  log('ok: undo and redo from the keyboard reach every participant');

  // the link without its key is refused, saying which key it needs; the viewer link is read-only
  const contextV = await browser.newContext(contextOptions);
  const pageV = await contextV.newPage();
  pageV.on('pageerror', (e) => errors.push(`V: ${e.message}`));
  await pageV.goto(`${base}/?session=${session.session_id}&name=eve`, { timeout: 20_000 });
  await waitFor(pageV, () => window.sculptTest && sculptTest.state() === 'closed', null, 'page V without a key: refused');
  const refusal = await pageV.textContent('#banner');
  check(/This link has no key.*needs its editor or viewer key/.test(refusal), `page V says which key it needs: "${refusal}"`);
  const atView = await stats(pageB);
  await pageV.goto(`${viewerLink}&name=vic`, { timeout: 20_000 });
  await waitFor(pageV, (seq) => window.sculptTest && sculptTest.connected() && sculptTest.seq() === seq && sculptTest.drawn(), atView.seq, `viewer page at seq ${atView.seq}`);
  check(await pageV.evaluate(() => sculptTest.readOnly()), 'the viewer link opens read-only');
  check(await pageV.isVisible('#read-only'), `page V says so: "${(await pageV.textContent('#read-only')).replace(/\s+/g, ' ').trim()}"`);
  check((await stats(pageV)).hash === atView.hash, 'page V holds the same chunk bytes');
  await drag(pageV, [-0.5, 0.0], [0.5, 0.1], 20);
  await pageV.keyboard.press('Control+z');
  await pageV.waitForTimeout(500);
  check(await pageV.evaluate(() => sculptTest.dabsSent()) === 0, 'a drag on the viewer page sends no dab');
  check((await stats(pageB)).seq === atView.seq, 'nothing the viewer page did reached the session');
  await contextV.close();

  // the server goes away: a clear message, then an automatic reconnect that resumes
  const seqBefore = await pageB.evaluate(() => sculptTest.seq());
  const exitCode = await server.stop();
  check(exitCode === 0, `the server stopped cleanly on SIGTERM (exit ${exitCode})`);
  await waitFor(pageA, () => !document.querySelector('#banner').hidden && sculptTest.state() !== 'connected', null, 'page A shows the drop');
  const banner = await pageA.textContent('#banner');
  check(/restarting|connection to the server was lost|Cannot reach the server/.test(banner), `page A says why: "${banner}"`);
  await server.start(port);
  // note: the restart replays the session's log (slow under the sanitizers), and the
  // page's backoff has grown meanwhile (up to 8 s)
  await waitFor(pageA, () => sculptTest.connected() && document.querySelector('#banner').hidden, null, 'page A reconnects', 60_000);
  await waitFor(pageB, () => sculptTest.connected(), null, 'page B reconnects', 60_000);
  const a3 = await stats(pageA);
  check(a3.seq === seqBefore && a3.hash === (await stats(pageB)).hash, `both pages reconnected and resumed at seq ${a3.seq}`);

  check(errors.length === 0, `no page errors${errors.length ? `: ${errors.join('; ')}` : ''}`);

  await browser.close();
  browser = null;
  const finalExit = await server.stop();
  check(finalExit === 0, `the restarted server stopped cleanly too (exit ${finalExit})`);
}

await runAndExit(main, { server, browser: () => browser, cancel: cancelDeadline, passed: () => `PASS in ${elapsed().toFixed(1)} s` });
