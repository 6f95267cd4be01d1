// End-to-end: two people in one session (docs/web.md, "Using it", "People"), against the real
// server in Debian's Chromium.
//
//   node tests/e2e/page_test.mjs --server build/release/server/sculpt-server [--web-dir web/dist]
//        [--screenshot docs/two-people]   (docs/two-people-1.png: alice's view while bob strokes,
//                                          -2.png: alice's mirrored ring, -3.png: bob's view)
//
// 1. people: alice's list shows bob (his colour, name, "idle"); bob's rename reaches alice
//    and survives bob's reload; while bob strokes alice reads "sculpting with Draw"; bob's
//    cursor in alice's view is a ring of bob's brush radius labelled with his tool; bob, who
//    did not create the session, can copy the link he came with;
// 2. keys: the ring redraws in the very next frame after ']' (pixels), shows a mirror image
//    with X symmetry on; Shift + drag smooths, Ctrl + drag inverts, F + drag resizes the
//    brush without sculpting.
// (words_test.mjs: the connection in words; touch_test.mjs: a phone.)
// Every wait is bounded; exit 0 pass, 1 fail, 2 usage, 77 skipped (support).

import { resolve } from 'node:path';
import {
  arg, check, deadline, difference, drag, joined, launch, log, modelOnScreen, openSession, parkMouse, pixels, runAndExit, Server, settle, setup, waitFor,
} from './support.mjs';

const env = setup('page_test', ' [--screenshot PREFIX]');
const screenshot = arg('screenshot', '');
const server = new Server(env);
const viewport = { width: 800, height: 520 };
const contextOptions = { viewport, ignoreHTTPSErrors: env.tls };
let browser = null;
const clear = deadline(115_000, () => server.kill());
const SMOOTH = 4;  // sculpt.v1.BrushTool.BRUSH_TOOL_SMOOTH

const peopleOf = (page) => page.evaluate(() => sculptTest.people());

// The canvas at full size, as grey levels, read in the frame right after `key` is pressed
// (in the page: the viewer's render loop callback runs before this one in that frame).
function nextFrameAfterKey(page, key) {
  return page.evaluate((k) => new Promise((done) => {
    const grab = () => {
      const src = document.querySelector('#view');
      const c = document.createElement('canvas');
      c.width = src.width;
      c.height = src.height;
      const g = c.getContext('2d');
      g.drawImage(src, 0, 0);
      return Array.from(g.getImageData(0, 0, c.width, c.height).data.filter((_, i) => i % 4 === 0));
    };
    requestAnimationFrame(() => {
      const before = grab();
      const frames = sculptTest.frames();
      window.dispatchEvent(new KeyboardEvent('keydown', { key: k }));
      requestAnimationFrame(() => {
        const after = grab();
        let changed = 0;
        for (let i = 0; i < before.length; ++i) if (Math.abs(before[i] - after[i]) > 20) changed += 1;
        done({ changed, rendered: sculptTest.frames() - frames });
      });
    });
  }), key);
}

async function hoverModel(page, fx = 0.1, fy = -0.1) {
  const p = await modelOnScreen(page);
  await page.mouse.move(p.cx + fx * p.r - 3, p.cy + fy * p.r);
  await page.mouse.move(p.cx + fx * p.r, p.cy + fy * p.r);
  await waitFor(page, () => sculptTest.ring().visible, null, 'the ring under the pointer');
}

async function shot(page, n) {
  if (!screenshot) return;
  const path = resolve(`${screenshot}-${n}.png`);
  await page.screenshot({ path });
  log(`screenshot saved to ${path}`);
}

async function people(alice, bob, base, info) {
  const bobId = await bob.evaluate(() => sculptTest.participantId());
  await waitFor(alice, (id) => sculptTest.people().some((p) => p.id === id), bobId, 'alice lists bob');
  let rows = await peopleOf(alice);
  check(rows.length === 2 && rows.some((p) => p.me && p.name === 'alice') && rows.find((p) => p.id === bobId).doing === 'idle',
    `alice's people list: ${JSON.stringify(rows)}`);
  // bob renames himself: alice sees it; bob's reload keeps it
  await bob.fill('#display-name', 'bob');
  await bob.dispatchEvent('#display-name', 'change');
  await waitFor(alice, (id) => sculptTest.people().some((p) => p.id === id && p.name === 'bob'), bobId, 'alice sees bob renamed');
  log('ok: a rename reaches the others');
  await bob.reload({ timeout: 20_000 });
  await joined(bob, 'bob again after a reload');
  check(await bob.inputValue('#display-name') === 'bob', 'the name survives a reload (localStorage)');
  const bobId2 = await bob.evaluate(() => sculptTest.participantId());
  await waitFor(alice, (id) => sculptTest.people().some((p) => p.id === id && p.name === 'bob'), bobId2, 'alice lists the reloaded bob as bob');
  // bob did not create the session: he copies the link he came with
  check(await bob.isVisible('#copy-editor-link') && await bob.inputValue('#editor-link') === `${base}/?session=${info.session_id}&key=${info.editor_key}`,
    'bob can copy the editor link he came with');
  // bob's cursor: a ring of his radius, labelled with his tool
  await hoverModel(bob, 0.3, 0.2);
  const bobRadius = await bob.evaluate(() => sculptTest.brushRadius());
  await waitFor(alice, ([id, r]) => sculptTest.cursors().some((c) => c.id === id && Math.abs(c.radius - r) < 1e-4 * r + 1e-6),
    [bobId2, bobRadius], 'alice draws bob\'s ring at his brush radius');
  const label = (await alice.evaluate(() => sculptTest.cursors()))[0].label;
  check(label === `bob #${bobId2} · Draw`, `bob's cursor is labelled with his name and tool: "${label}"`);
  // while bob strokes, alice reads what he does
  const p = await modelOnScreen(bob);
  await bob.mouse.move(p.cx - 0.1 * p.r, p.cy + 0.3 * p.r);
  await bob.mouse.down();
  for (let i = 1; i <= 8; ++i) await bob.mouse.move(p.cx + (-0.1 + 0.05 * i) * p.r, p.cy + 0.3 * p.r);
  await waitFor(alice, (id) => sculptTest.people().some((q) => q.id === id && q.doing === 'sculpting with Draw'), bobId2, 'alice reads "sculpting with Draw"');
  log('ok: alice reads "bob: sculpting with Draw"');
  await shot(alice, 1);
  await bob.mouse.up();
  await waitFor(alice, (id) => sculptTest.people().some((q) => q.id === id && q.doing === 'idle'), bobId2, 'bob idle again');
  await settle(bob, 'bob\'s stroke');
  return bobId2;
}

async function keys(alice, bob) {
  await hoverModel(alice);
  const r0 = await alice.evaluate(() => sculptTest.ring().radius);
  const frame = await nextFrameAfterKey(alice, ']');
  const r1 = await alice.evaluate(() => sculptTest.ring().radius);
  check(frame.rendered === 1 && frame.changed > 30 && Math.abs(r1 / r0 - 1.15) < 0.02,
    `']' redraws the ring in the next frame (${frame.changed} pixels changed, radius x${(r1 / r0).toFixed(3)})`);
  await alice.check('#mirror-x');
  await hoverModel(alice, 0.18, -0.05);
  check((await alice.evaluate(() => sculptTest.ring().mirrors)) === 1, 'X symmetry shows one mirrored ring');
  if (screenshot) {
    // the whole model: the panel closed
    await alice.click('#panel-toggle');
    await hoverModel(alice, 0.18, -0.05);
    await shot(alice, 2);
    await alice.click('#panel-toggle');
  }
  await alice.uncheck('#mirror-x');

  const strokes = () => alice.evaluate(() => sculptTest.strokes());
  await alice.keyboard.down('Shift');
  await drag(alice, [-0.3, 0.1], [0.1, 0.1], 8);
  await alice.keyboard.up('Shift');
  check((await alice.evaluate(() => sculptTest.lastBrush().tool)) === SMOOTH, 'Shift + drag on the model smooths');
  await alice.keyboard.down('Control');
  await drag(alice, [-0.3, -0.2], [0.1, -0.2], 8);
  await alice.keyboard.up('Control');
  check((await alice.evaluate(() => sculptTest.lastBrush().invert)) === true, 'Ctrl + drag on the model inverts');
  await settle(alice, 'the Shift and Ctrl strokes');

  const before = await strokes();
  const rBefore = await alice.evaluate(() => sculptTest.brushRadius());
  await hoverModel(alice);
  const at = await modelOnScreen(alice);
  await alice.keyboard.down('f');
  await alice.mouse.move(at.cx, at.cy);
  await alice.mouse.down();
  for (let i = 1; i <= 10; ++i) await alice.mouse.move(at.cx + 10 * i, at.cy);
  await alice.mouse.up();
  await alice.keyboard.up('f');
  const rAfter = await alice.evaluate(() => sculptTest.brushRadius());
  const ring = await alice.evaluate(() => sculptTest.ring().radius);
  check(rAfter > rBefore * 1.5 && Math.abs(ring - rAfter) < 1e-6 * rAfter && (await strokes()) === before,
    `F + drag resizes the brush (radius x${(rAfter / rBefore).toFixed(2)}, the ring with it) and sculpts nothing`);
  await parkMouse(alice);
}

async function main() {
  const port = await server.start();
  const base = server.origin(port);
  log(`server up on ${base}`);
  browser = await launch(env);
  const errors = [];
  const info = await server.create('two people', 'icosphere:3');
  const { page: alice } = await openSession(browser, base, info, { name: 'alice', contextOptions, errors });
  const imgBefore = await pixels(alice);
  await drag(alice, [-0.3, -0.2], [0.6, -0.1], 20);
  await settle(alice, 'alice\'s stroke');
  check(difference(imgBefore, await pixels(alice)) > 0.002, 'alice\'s stroke shows');
  // note: no name in bob's link: the name he types is kept by his browser
  const { context: contextB, page: bob } = await openSession(browser, base, info, { label: 'bob', what: 'bob joined', contextOptions, errors });

  await people(alice, bob, base, info);
  await keys(alice, bob);
  if (screenshot) {
    // bob's side: alice's ring, name and tool on the model, both in his list
    await hoverModel(alice, 0.25, 0.15);
    await waitFor(bob, () => sculptTest.cursors().some((c) => c.radius > 0), null, 'bob sees alice\'s ring');
    await bob.waitForTimeout(300);
    await shot(bob, 3);
  }
  await contextB.close();
  check(errors.length === 0, `no page errors${errors.length ? `: ${errors.join('; ')}` : ''}`);
}

await runAndExit(main, { server, browser: () => browser, cancel: clear });
