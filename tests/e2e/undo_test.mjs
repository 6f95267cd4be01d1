// End-to-end undo per participant (docs/server.md, "Undo"): the real sculpt-server and two,
// then three, pages in headless Chromium (Debian's `chromium`, driven by playwright-core).
//
//   node tests/e2e/undo_test.mjs --server build/release/server/sculpt-server [--web-dir web/dist]
//
// 1. page A (alice) creates a session, page B (bob) opens its editor link;
// 2. A strokes the upper part of the model, B the lower part, apart;
// 3. Ctrl+Z in A takes back A's stroke and not B's newer one: both pages show the faces of
//    B's stroke alone; Ctrl+Shift+Z in A brings hers back;
// 4. A reloads the page (a new participant, the same undo identity kept in localStorage):
//    Ctrl+Z takes back her stroke from before the reload and not B's; redo;
// 5. page C (carol) joins and strokes the lower right, apart from A's stroke; Ctrl+Z in A
//    takes back A's stroke alone (B's and C's newer ones stay) in all three pages; redo;
// 6. B strokes over A's stroke; Ctrl+Z in A is refused: the page shows the server's message
//    naming "bob (participant ID)", and the mesh stays as it is.
// Every wait is bounded; the server is stopped whatever happens. Exit 0 pass, 1 fail,
// 2 usage, 77 skipped (support.mjs).

import {
  check, deadline, drag, joined, launch, log, parkMouse, runAndExit, Server, settle, setup, stats, waitFor,
} from './support.mjs';

const env = setup('undo_test');
const server = new Server(env);
// note: as wide as browser_test.mjs: at 640 px the panel covers the left of the model
const viewport = { width: 960, height: 640 };
const contextOptions = { viewport, ignoreHTTPSErrors: env.tls };
let browser = null;
const clear = deadline(150_000, () => server.kill());

async function main() {
  const port = await server.start();
  const base = server.origin(port);
  log(`server up on ${base} (data ${server.dataDir})`);
  browser = await launch(env);
  const errors = [];
  const pageA = await (await browser.newContext(contextOptions)).newPage();
  pageA.on('pageerror', (e) => errors.push(`A: ${e.message}`));
  await pageA.goto(`${base}/?name=alice`, { timeout: 20_000 });
  await pageA.fill('#new-name', 'e2e-undo');
  await pageA.click('#create-button');
  await pageA.waitForURL(/[?&]session=[^&]+&key=[A-Za-z0-9_-]{22,}/, { timeout: 20_000 });
  const editorLink = await pageA.evaluate(() => sculptTest.editorLink());
  await joined(pageA, 'page A: joined, snapshot drawn');
  const pageB = await (await browser.newContext(contextOptions)).newPage();
  pageB.on('pageerror', (e) => errors.push(`B: ${e.message}`));
  await pageB.goto(`${editorLink}&name=bob`, { timeout: 20_000 });
  await joined(pageB, 'page B: joined, snapshot drawn');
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

  // A reloads: a new connection (another participant id), the same undo identity (kept in
  // the browser's localStorage), so Ctrl+Z still takes back her stroke from before, not B's
  const aId = await pageA.evaluate(() => sculptTest.participantId());
  await pageA.reload({ timeout: 20_000 });
  await joined(pageA, 'page A again after a reload');
  await waitFor(pageA, (faces) => sculptTest.faces() === faces, afterAB.faces, 'page A holds both strokes after the reload');
  const aId2 = await pageA.evaluate(() => sculptTest.participantId());
  check(aId2 !== aId, `the reloaded page is another participant (${aId} -> ${aId2})`);
  await pageA.keyboard.press('Control+z');
  await waitFor(pageB, (faces) => sculptTest.faces() === faces, bobAlone, `after A's reload, Ctrl+Z in A leaves B's stroke alone in page B (${bobAlone} faces)`);
  await waitFor(pageA, (faces) => sculptTest.faces() === faces, bobAlone, 'page A too');
  check((await stats(pageA)).hash === (await stats(pageB)).hash, 'both pages hold the same chunks');
  log('ok: after a reload Ctrl+Z in A still undid A\'s stroke, not B\'s');
  await pageA.keyboard.press('Control+Shift+z');
  await waitFor(pageB, (faces) => sculptTest.faces() === faces, afterAB.faces, 'redo after the reload: A\'s stroke is back in page B');

  // a third person, C, strokes the lower right of the model, apart from A's stroke (undo
  // footprints are coarser than a stroke: B's stroke is too near to be undone around C's):
  // Ctrl+Z in A takes back A's stroke alone, B's and C's newer ones staying, in all three pages
  const pageC = await (await browser.newContext(contextOptions)).newPage();
  pageC.on('pageerror', (e) => errors.push(`C: ${e.message}`));
  await pageC.goto(`${editorLink}&name=carol`, { timeout: 20_000 });
  await joined(pageC, 'page C: joined, snapshot drawn');
  await waitFor(pageC, (faces) => sculptTest.faces() === faces, afterAB.faces, 'page C holds both strokes');
  await drag(pageC, [0.45, 0.3], [0.5, 0.35], 12);
  await settle(pageC, 'page C');
  await parkMouse(pageC);
  const afterABC = await stats(pageC);
  check(afterABC.faces > afterAB.faces, `C's stroke refined the mesh too (${afterABC.faces} faces)`);
  await waitFor(pageA, (seq) => sculptTest.seq() >= seq, afterABC.seq, 'page A at page C\'s seq');
  await waitFor(pageB, (seq) => sculptTest.seq() >= seq, afterABC.seq, 'page B at page C\'s seq');
  const withoutAlice = afterABC.faces - (afterA.faces - base0.faces);
  await pageA.keyboard.press('Control+z');
  for (const [page, name] of [[pageA, 'A'], [pageB, 'B'], [pageC, 'C']])
    await waitFor(page, (faces) => sculptTest.faces() === faces, withoutAlice, `page ${name} shows B's and C's strokes without A's (${withoutAlice} faces)`);
  const [hA, hB, hC] = await Promise.all([pageA, pageB, pageC].map(async (p) => (await stats(p)).hash));
  check(hA === hB && hB === hC, 'the three pages hold the same chunks');
  log('ok: with three people, Ctrl+Z in A undid A\'s stroke only');
  await pageA.keyboard.press('Control+Shift+z');
  await waitFor(pageC, (faces) => sculptTest.faces() === faces, afterABC.faces, 'redo: A\'s stroke is back in page C');
  await waitFor(pageB, (faces) => sculptTest.faces() === faces, afterABC.faces, 'and in page B');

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

await runAndExit(main, { server, browser: () => browser, cancel: clear, tailLines: 60 });
