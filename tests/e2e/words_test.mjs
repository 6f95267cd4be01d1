// End-to-end: the page says what happened in words, never codes (docs/web.md, "Words, not
// codes"), against the real server in Debian's Chromium.
//
//   node tests/e2e/words_test.mjs --server build/release/server/sculpt-server [--web-dir web/dist]
//
// 1. the server stopped with SIGSTOP for 3 s is shown as stalled within about 2 s (and a drag
//    meanwhile neither sculpts nor turns the camera, and the page says sculpting is paused),
//    then as connected after SIGCONT;
// 2. a restart: the drop in words ("Sculpting is paused."), then "The server restarted; you
//    are back.";
// 3. an unknown session and a wrong key are said in words, without codes.
// Every wait is bounded; exit 0 pass, 1 fail, 2 usage, 77 skipped (support.mjs).

import {
  check, deadline, drag, launch, log, modelOnScreen, openSession, parkMouse, runAndExit, Server, settle, setup, waitFor,
} from './support.mjs';

const env = setup('words_test');
const server = new Server(env);
const viewport = { width: 640, height: 440 };
const contextOptions = { viewport, ignoreHTTPSErrors: env.tls };
let browser = null;
const clear = deadline(110_000, () => { server.process.kill('SIGCONT'); server.kill(); });

async function words(alice, base, port, info) {
  // SIGSTOP in the middle of a stroke: the server answers nothing; 2 s later the page says it
  // is stalled (and ends the stroke: its end reaches the server when it runs again)
  const m = await modelOnScreen(alice);
  await alice.mouse.move(m.cx - 0.1 * m.r, m.cy + 0.2 * m.r);
  await alice.mouse.down();
  for (let i = 1; i <= 5; ++i) await alice.mouse.move(m.cx + (-0.1 + 0.06 * i) * m.r, m.cy + 0.2 * m.r);
  server.process.kill('SIGSTOP');
  const stoppedAt = Date.now();
  try {
    await waitFor(alice, () => sculptTest.state() === 'stalled', null, 'the page shows the server stalled', 6_000);
    await alice.mouse.up();
    const dabs = await alice.evaluate(() => sculptTest.dabsSent());
    const after = (Date.now() - stoppedAt) / 1000;
    const banner = await alice.evaluate(() => sculptTest.banner());
    check(/has not answered for 2 s: sculpting is paused/.test(banner), `stalled after ${after.toFixed(1)} s: "${banner}"`);
    const cam = await alice.evaluate(() => sculptTest.cameraDistance() + sculptTest.target().join());
    await drag(alice, [-0.3, 0.0], [0.3, 0.1], 10);
    await waitFor(alice, () => /paused/.test(document.querySelector('#toast').textContent), null, 'the page says sculpting is paused');
    check((await alice.evaluate(() => sculptTest.dabsSent())) === dabs
      && (await alice.evaluate(() => sculptTest.cameraDistance() + sculptTest.target().join())) === cam,
    'a drag on the model while stalled sends nothing and does not turn the view');
    await alice.waitForTimeout(Math.max(0, 3000 - (Date.now() - stoppedAt)));
  } finally {
    server.process.kill('SIGCONT');
  }
  await waitFor(alice, () => sculptTest.state() === 'connected' && !sculptTest.banner(), null, 'connected again after SIGCONT', 10_000);
  log('ok: after SIGCONT the page says connected');
  // the stroke the stall cut short was closed: the next one is taken
  const strokes = await alice.evaluate(() => sculptTest.strokes());
  await drag(alice, [-0.1, -0.3], [0.5, -0.3], 10);
  await settle(alice, 'a stroke after the stall');
  check((await alice.evaluate(() => sculptTest.strokes())) === strokes + 1 && !/already open/.test(await alice.evaluate(() => sculptTest.lastError())),
    'the first stroke after the stall is taken (the one it cut short was ended)');

  // a restart, in words
  check(await server.stop() === 0, 'the server stopped on SIGTERM');
  await waitFor(alice, () => sculptTest.state() === 'reconnecting', null, 'the page shows the drop');
  const drop = await alice.evaluate(() => sculptTest.banner());
  check(/restarting|Cannot reach the server|connection to the server was lost/.test(drop) && /Sculpting is paused/.test(drop) && !/\d{4}|[A-Z]{3,}_/.test(drop),
    `the drop in words: "${drop}"`);
  await server.start(port);
  await waitFor(alice, () => sculptTest.connected() && /you are back/.test(document.querySelector('#toast').textContent), null, 'back after the restart', 40_000);
  check(/The server restarted; you are back/.test(await alice.textContent('#toast')), 'the page says "The server restarted; you are back."');

  // links that cannot work, in words
  const context = await browser.newContext(contextOptions);
  const page = await context.newPage();
  for (const [url, want] of [
    [`${base}/?session=no-such-session&key=abc&name=eve`, /This session no longer exists/],
    [`${base}/?session=${info.session_id}&key=wrong-key&name=eve`, /This link's key is wrong: ask for a new link/],
  ]) {
    await page.goto(url, { timeout: 20_000 });
    await waitFor(page, () => window.sculptTest && sculptTest.state() === 'closed', null, `refused: ${url}`);
    const text = await page.evaluate(() => document.querySelector('#banner').firstChild.textContent);
    check(want.test(text) && !/NOT_FOUND|PERMISSION_DENIED|1008|WebSocket/.test(text), `said in words: "${text}"`);
  }
  await context.close();
}

async function main() {
  const port = await server.start();
  const base = server.origin(port);
  log(`server up on ${base}`);
  browser = await launch(env);
  const errors = [];
  const info = await server.create('words', 'icosphere:3');
  const { page: alice } = await openSession(browser, base, info, { name: 'alice', label: '', contextOptions, errors });
  await alice.click('#panel-toggle');  // note: at this width the panel covers the model's left
  await drag(alice, [-0.2, -0.2], [0.5, -0.1], 10);
  await settle(alice, 'a stroke');
  await parkMouse(alice);
  await words(alice, base, port, info);
  check(errors.length === 0, `no page errors${errors.length ? `: ${errors.join('; ')}` : ''}`);
}

// note: a server stopped by SIGSTOP (the stall case) is woken first, so it can stop
await runAndExit(main, {
  server, browser: () => browser, cancel: clear,
  cleanup: () => { if (server.process) server.process.kill('SIGCONT'); },
});
