// Refreshes the pictures of the page in docs/ from the page as it is now, against the real
// server in Debian's Chromium (the helpers of tests/e2e/support.mjs), and checks the layout
// they show:
//
//   node scripts/screenshots.mjs --server build/release/server/sculpt-server [--web-dir web/dist] [--out docs]
//
// writes, in --out (docs/ by default):
//   screenshot.png            a sculpted session (a symmetric clay face, 1200x800, the panel
//                             open) with another person's cursor;
//   screenshot-wireframe.png  the same with the wireframe (the adaptive detail);
//   screenshot-phone.png      the same session on a 390x844 phone, the panel open;
// and fails (exit 1) when the open panel covers the Undo button or the model's centre on the
// phone or on the default desktop viewport (1280x720). Look at each picture before committing
// it. docs/two-people-*.png come from `node tests/e2e/page_test.mjs --server ... --screenshot
// docs/two-people`.

import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import {
  arg, check, deadline, drag, launch, log, openSession, parkMouse, repo, runAndExit, Server, settle, setup,
} from '../tests/e2e/support.mjs';

const env = setup('screenshots', ' [--out DIR]');
const out = resolve(arg('out', join(repo, 'docs')));
const server = new Server(env);
let browser = null;
const clear = deadline(240_000, () => server.kill());

// Whether the open panel covers the Undo button or the model's centre (client pixels).
function layout(page) {
  return page.evaluate(() => {
    const rect = (sel) => document.querySelector(sel).getBoundingClientRect();
    const panel = rect('#panel');
    const undo = rect('#undo');
    const [x, y, z] = sculptTest.target();
    const c = sculptTest.project(x, y, z);
    const overlaps = (a, b) => a.left < b.right && b.left < a.right && a.top < b.bottom && b.top < a.bottom;
    const inside = (r, p) => p.x >= r.left && p.x <= r.right && p.y >= r.top && p.y <= r.bottom;
    return {
      open: getComputedStyle(document.querySelector('#panel')).display !== 'none',
      undo: overlaps(panel, undo),
      centre: inside(panel, c),
      panel: [panel.left, panel.top, panel.right, panel.bottom].map(Math.round),
      model: [Math.round(c.x), Math.round(c.y)],
    };
  });
}

async function openPanel(page, open) {
  const isOpen = await page.evaluate(() => !document.body.classList.contains('panel-closed'));
  if (isOpen !== open) await page.click('#panel-toggle');
}

// note: every picture is saved before the layout is judged, so a bad layout can be seen
const covered = [];
async function checkLayout(page, what) {
  await openPanel(page, true);
  const l = await layout(page);
  const said = `${what}: the open panel (${l.panel.join(', ')}) covers ${l.undo ? 'the Undo button' : ''}${l.undo && l.centre ? ' and ' : ''}${l.centre ? 'the model\'s centre' : ''}${!l.undo && !l.centre ? 'neither the Undo button nor the model\'s centre' : ''} (${l.model.join(', ')})`;
  if (!l.open || l.undo || l.centre) covered.push(said);
  else log(`ok: ${said}`);
}

// The panel's brush controls (selector -> value), as a person would set them.
function setControls(page, values) {
  return page.evaluate((v) => {
    for (const [sel, value] of Object.entries(v)) {
      const e = document.querySelector(sel);
      if (e.type === 'checkbox') e.checked = value; else e.value = value;
      e.dispatchEvent(new Event('input', { bubbles: true }));
    }
  }, values);
}

async function main() {
  const port = await server.start();
  const base = server.origin(port);
  log(`server up on ${base}`);
  browser = await launch(env);
  const info = await server.create('clay study', 'icosphere:4');
  const errors = [];

  // alice sculpts a face, from the front: the symmetry plane x = 0 runs down the middle
  const desk = { viewport: { width: 1200, height: 800 }, ignoreHTTPSErrors: env.tls };
  const { page: alice } = await openSession(browser, base, info, { name: 'alice', contextOptions: desk, errors });
  await alice.mouse.move(1000, 700);
  await alice.mouse.down({ button: 'right' });
  for (let i = 1; i <= 10; ++i) await alice.mouse.move(1000 + 4.3 * i, 700);
  await alice.mouse.up({ button: 'right' });
  // [tool, panel values, from, to, pointer moves]
  const strokes = [
    ['Clay', { '#mirror-x': true, '#strength': '80', '#radius': '620' }, [-0.7, -0.3], [-0.1, -0.4], 30],
    ['Crease', { '#radius': '470', '#strength': '90' }, [-0.55, -0.05], [-0.2, -0.08], 15],
    ['Draw', { '#radius': '620', '#strength': '70' }, [0.0, -0.25], [0.0, 0.25], 20],
    ['Crease', { '#radius': '520', '#strength': '70' }, [-0.45, 0.5], [-0.02, 0.58], 25],
    ['Inflate', { '#radius': '680', '#strength': '40' }, [-0.6, 0.25], [-0.5, 0.3], 6],
  ];
  for (const [tool, values, from, to, steps] of strokes) {
    await alice.selectOption('#tool', { label: tool });
    await setControls(alice, values);
    await drag(alice, from, to, steps);
    await settle(alice, `${tool} stroke`);
  }
  await parkMouse(alice);
  await checkLayout(alice, '1200x800');

  // bob hovers over the cheek: alice sees his cursor, his name and tool
  const { context: bobContext, page: bob } = await openSession(browser, base, info, { name: 'bob', contextOptions: desk, errors });
  const p = await bob.evaluate(() => {
    const [x, y, z] = sculptTest.target();
    return sculptTest.project(x, y, z);
  });
  await bob.mouse.move(p.x + 10, p.y + 70);
  await bob.mouse.move(p.x + 14, p.y + 74);
  await alice.waitForFunction(() => sculptTest.cursors().some((c) => c.radius > 0), null, { timeout: 20_000 });
  await alice.waitForTimeout(500);
  await alice.screenshot({ path: join(out, 'screenshot.png') });
  await alice.check('#wireframe');
  await alice.waitForFunction(() => sculptTest.drawn(), null, { timeout: 20_000 });
  await alice.waitForTimeout(500);
  await alice.screenshot({ path: join(out, 'screenshot-wireframe.png') });
  log(`saved ${out}/screenshot.png and screenshot-wireframe.png`);
  await bobContext.close();

  // the default desktop viewport, and a phone
  const { context: wide, page: carol } = await openSession(browser, base, info, { name: 'carol', errors, contextOptions: { ignoreHTTPSErrors: env.tls } });
  const size = carol.viewportSize();
  await checkLayout(carol, `the default viewport (${size.width}x${size.height})`);
  const widePath = join(tmpdir(), 'sculpt-screenshot-default-viewport.png');
  await carol.screenshot({ path: widePath });
  log(`saved ${widePath} (not for docs/: look at it)`);
  await wide.close();
  const { page: phone } = await openSession(browser, base, info, {
    name: 'pat', timeout: 30_000,
    contextOptions: { viewport: { width: 390, height: 844 }, hasTouch: true, isMobile: true, ignoreHTTPSErrors: env.tls },
  });
  await checkLayout(phone, '390x844');
  await phone.waitForTimeout(300);
  await phone.screenshot({ path: join(out, 'screenshot-phone.png') });
  log(`saved ${out}/screenshot-phone.png`);
  check(covered.length === 0, covered.length ? covered.join('; ') : 'the panel covers neither the Undo button nor the model\'s centre');
  check(errors.length === 0, `no page errors${errors.length ? `: ${errors.join('; ')}` : ''}`);
}

await runAndExit(main, { server, browser: () => browser, cancel: clear, label: 'screenshots', passed: () => 'done' });
