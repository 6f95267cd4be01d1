// End-to-end: a phone (docs/web.md, "Touch and small screens"), against the real server in
// Debian's Chromium with a 390x844 touch viewport (playwright's hasTouch and isMobile; touches
// through the DevTools protocol, two at once).
//
//   node tests/e2e/touch_test.mjs --server build/release/server/sculpt-server [--web-dir web/dist]
//
// 1. the panel starts closed and, open, covers less than half the screen and neither the
//    model's centre nor the Undo button (scripts/screenshots.mjs shows it);
// 2. a two-finger pinch zooms (the camera distance changes) and sends no dab;
// 3. two fingers moving together orbit: the camera turns about the target at the same
//    distance, no dab is sent and the mesh stays as it was;
// 4. one finger on the model sculpts.
// Every wait is bounded; exit 0 pass, 1 fail, 2 usage, 77 skipped (support.mjs).

import {
  check, deadline, launch, log, modelOnScreen, openSession, runAndExit, Server, settle, setup,
} from './support.mjs';

const env = setup('touch_test');
const server = new Server(env);
let browser = null;
const clear = deadline(100_000, () => server.kill());

// CDP touch points at (x, y) pairs
function touch(cdp, type, points) {
  return cdp.send('Input.dispatchTouchEvent', {
    type, touchPoints: points.map(([x, y], id) => ({ x, y, id, radiusX: 5, radiusY: 5, force: 1 })),
  });
}

async function phone(base, info) {
  const { context, page } = await openSession(browser, base, info, {
    name: 'pat', what: 'the phone joined', timeout: 30_000,
    contextOptions: { viewport: { width: 390, height: 844 }, hasTouch: true, isMobile: true, ignoreHTTPSErrors: env.tls },
  });
  check(await page.evaluate(() => document.body.classList.contains('panel-closed')) && !(await page.isVisible('#panel')),
    'on a phone the panel starts closed');
  await page.tap('#panel-toggle');
  const box = await page.locator('#panel').boundingBox();
  check(box && (box.width * box.height) / (390 * 844) < 0.5, `open, it covers ${((box.width * box.height) / (390 * 844) * 100).toFixed(0)}% of the screen`);
  const undo = await page.locator('#undo').boundingBox();
  const centre = await modelOnScreen(page);
  check(box.y + box.height < centre.cy && box.y + box.height < undo.y,
    `and ends (y ${(box.y + box.height).toFixed(0)}) above the model's centre (y ${centre.cy.toFixed(0)}) and the Undo button (y ${undo.y.toFixed(0)})`);
  await page.tap('#panel-toggle');
  check(!(await page.isVisible('#panel')), 'and closes again');

  const cdp = await context.newCDPSession(page);
  const p = await modelOnScreen(page);
  const dist0 = await page.evaluate(() => sculptTest.cameraDistance());
  const dabs0 = await page.evaluate(() => sculptTest.dabsSent());
  // two fingers on the model, spreading apart: a pinch
  await touch(cdp, 'touchStart', [[p.cx - 30, p.cy], [p.cx + 30, p.cy]]);
  for (let i = 1; i <= 10; ++i) {
    await touch(cdp, 'touchMove', [[p.cx - 30 - 3 * i, p.cy], [p.cx + 30 + 3 * i, p.cy]]);
    await page.waitForTimeout(20);
  }
  await touch(cdp, 'touchEnd', []);
  await page.waitForTimeout(400);
  const dist1 = await page.evaluate(() => sculptTest.cameraDistance());
  check(dist1 < dist0 * 0.9 && (await page.evaluate(() => sculptTest.dabsSent())) === dabs0,
    `a two-finger pinch zooms (camera distance ${dist0.toFixed(2)} -> ${dist1.toFixed(2)}) and sends no dab`);
  // two fingers on the model moving together, the same distance apart: an orbit
  const o = await modelOnScreen(page);
  const before = await page.evaluate(() => ({ dir: sculptTest.cameraDirection(), dist: sculptTest.cameraDistance(), hash: sculptTest.hash(), seq: sculptTest.seq() }));
  await touch(cdp, 'touchStart', [[o.cx - 40, o.cy], [o.cx + 40, o.cy]]);
  for (let i = 1; i <= 10; ++i) {
    await touch(cdp, 'touchMove', [[o.cx - 40 + 8 * i, o.cy + 2 * i], [o.cx + 40 + 8 * i, o.cy + 2 * i]]);
    await page.waitForTimeout(20);
  }
  await touch(cdp, 'touchEnd', []);
  await page.waitForTimeout(400);  // note: the controls' damping runs on for a few frames
  const after = await page.evaluate(() => ({ dir: sculptTest.cameraDirection(), dist: sculptTest.cameraDistance(), hash: sculptTest.hash(), seq: sculptTest.seq() }));
  const degrees = (Math.acos(Math.min(1, before.dir.reduce((sum, v, k) => sum + v * after.dir[k], 0))) * 180) / Math.PI;
  check(degrees > 5 && Math.abs(after.dist / before.dist - 1) < 0.05,
    `two fingers moving together orbit: the view turned ${degrees.toFixed(1)} degrees, the distance ${before.dist.toFixed(2)} -> ${after.dist.toFixed(2)}`);
  check((await page.evaluate(() => sculptTest.dabsSent())) === dabs0 && after.hash === before.hash && after.seq === before.seq,
    'and sent no dab: the mesh is as it was');
  // one finger on the model sculpts
  const q = await modelOnScreen(page);
  await touch(cdp, 'touchStart', [[q.cx - 0.3 * q.r, q.cy]]);
  for (let i = 1; i <= 12; ++i) {
    await touch(cdp, 'touchMove', [[q.cx + (-0.3 + 0.05 * i) * q.r, q.cy]]);
    await page.waitForTimeout(20);
  }
  await touch(cdp, 'touchEnd', []);
  await settle(page, 'the finger stroke');
  check((await page.evaluate(() => sculptTest.dabsSent())) > dabs0, 'one finger on the model sculpts');
  await context.close();
}

async function main() {
  const port = await server.start();
  const base = server.origin(port);
  log(`server up on ${base}`);
  browser = await launch(env);
  const info = await server.create('phone', 'icosphere:3');
  await phone(base, info);
}

await runAndExit(main, { server, browser: () => browser, cancel: clear });
