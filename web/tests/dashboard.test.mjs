// Browser tests of the dashboard against a real `convoy serve` (embedded simulated
// warehouse: four simulated robots on ptys, simulated camera, real detector, control loop
// and serial link), in Debian's Chromium. Screenshots go to artifacts/screenshots/.
//
//   cargo build --release --bin convoy && (cd web && npm run build && npm test)

import assert from 'node:assert/strict';
import { after, before, test } from 'node:test';
import { mkdirSync } from 'node:fs';
import { join } from 'node:path';
import { SCREENSHOTS, launchBrowser, screenshot, sleep, startServer, waitFor } from './harness.mjs';

let server;
let browser;
let page;
const consoleErrors = [];

before(async () => {
  server = await startServer();
  browser = await launchBrowser();
  page = await browser.newPage();
  page.on('pageerror', (e) => consoleErrors.push(String(e)));
  await page.goto(server.url);
});

after(async () => {
  await browser?.close();
  await server?.stop();
});

/** Robots as the page's store holds them. */
const robots = () =>
  page.evaluate(() =>
    [...window.convoy.store.robots.values()].map((r) => ({ id: r.id, pose: r.pose, v: r.v, omega: r.omega, online: r.online, formationId: r.formationId })),
  );

/** The cell (column, row) under a world point, with the page's map. */
const cellOf = (map, p) => ({
  x: Math.floor((p.x - map.originM.x) / map.cellSizeM),
  y: map.height - 1 - Math.floor((p.y - map.originM.y) / map.cellSizeM),
});

/** 4-connected BFS step counts from `from` over free cells not in `blockedExtra`. */
function bfs(map, from, blockedExtra) {
  const key = (c) => c.y * map.width + c.x;
  const extra = new Set(blockedExtra.map(key));
  const dist = new Map([[key(from), 0]]);
  const cells = [from];
  for (let i = 0; i < cells.length; i++) {
    const c = cells[i];
    for (const [dx, dy] of [[1, 0], [-1, 0], [0, 1], [0, -1]]) {
      const n = { x: c.x + dx, y: c.y + dy };
      if (n.x < 0 || n.y < 0 || n.x >= map.width || n.y >= map.height) continue;
      const k = key(n);
      if (map.blocked[k] || extra.has(k) || dist.has(k)) continue;
      dist.set(k, dist.get(key(c)) + 1);
      cells.push(n);
    }
  }
  return cells.map((c) => ({ ...c, d: dist.get(key(c)) }));
}

async function clickCell(c) {
  const p = await page.evaluate(([x, y]) => window.convoy.clientOfCell(x, y), [c.x, c.y]);
  assert.ok(p, 'map drawn');
  await page.mouse.click(p.x, p.y);
}

/** Picks, through the UI, a start on a free robot's cell and a goal `dist` cells ahead of it
 * (a cell it can reach without passing another robot). Returns the cells. */
async function pickTask(dist) {
  const map = await page.evaluate(() => {
    const m = window.convoy.store.map;
    return { ...m, blocked: [...m.blocked] };
  });
  const busy = await page.evaluate(() =>
    [...window.convoy.store.formations.values()].filter((f) => !/completed|aborted/.test(f.state)).flatMap((f) => f.members),
  );
  const all = (await robots()).filter((r) => r.pose);
  let pick = null;
  for (const r of all.filter((r) => !busy.includes(r.id))) {
    const here = cellOf(map, r.pose);
    const others = all.filter((o) => o.id !== r.id).map((o) => cellOf(map, o.pose));
    const goal = bfs(map, here, others).find((c) => c.d === dist);
    if (goal) {
      pick = { start: here, goal: { x: goal.x, y: goal.y } };
      break;
    }
  }
  assert.ok(pick, `a free robot with a free cell ${dist} steps ahead`);
  await page.click('[data-testid=pick-start]');
  await clickCell(pick.start);
  await clickCell(pick.goal); // the form moves on to the goal after the start
  assert.equal(await page.textContent('[data-testid=start-cell]'), `(${pick.start.x}, ${pick.start.y})`);
  assert.equal(await page.textContent('[data-testid=goal-cell]'), `(${pick.goal.x}, ${pick.goal.y})`);
  return pick;
}

test('the page loads with the map, a live connection and no script errors', async () => {
  assert.equal(await page.title(), 'Convoy — fleet control');
  await waitFor(() => page.evaluate(() => window.convoy.store.map !== null), 10000, 'map loaded');
  await waitFor(async () => (await page.textContent('[data-testid=conn]')) === 'live', 10000, 'telemetry live');
  const map = await page.evaluate(() => window.convoy.store.map);
  assert.ok(map.width > 1 && map.height > 1, 'map has a size');
  assert.ok(await page.isVisible('[data-testid=estop]'), 'e-stop visible');
  assert.ok(await page.isHidden('[data-testid=banner]'), 'no connection banner while live');
  await screenshot(page, '01-loaded');
  assert.deepEqual(consoleErrors, []);
});

test('four robots appear in the table and on the map', async () => {
  await waitFor(async () => (await robots()).filter((r) => r.pose).length === 4, 10000, 'four robots with poses');
  await waitFor(async () => (await page.$$('[data-testid=robots] tbody tr[data-robot]')).length === 4, 5000, 'four table rows');
  const rows = await page.$$eval('[data-testid=robots] tbody tr[data-robot]', (trs) => trs.map((tr) => tr.textContent));
  for (const r of rows) assert.match(r, /online/);
  // The plots show the selected robot's signals.
  await waitFor(async () => (await page.$$('[data-testid=plots] .uplot')).length === 3, 5000, 'three charts');
});

test('a task submitted through the UI previews its route, runs and completes; robots move', async () => {
  const before = await robots();
  const { goal } = await pickTask(6);
  await page.click('[data-testid=preview]');
  await waitFor(async () => /Route \S+: \d+ cells/.test(await page.textContent('[data-testid=route-info]')), 5000, 'route preview');
  const preview = await page.evaluate(() => window.convoy.store.preview);
  assert.ok(preview.cells.length >= 7, 'a route of at least 7 cells');
  assert.deepEqual(preview.cells[preview.cells.length - 1], goal);
  await screenshot(page, '02-task-preview');
  await page.fill('[data-testid=robot-count]', '2');
  await page.click('[data-testid=submit-task]');
  const op = await waitFor(
    async () => (await page.$('[data-testid^=formation-][data-state=running]')) ?? (await page.$('[data-testid^=task-][data-state=running]')),
    10000,
    'a running formation or task',
  );
  assert.ok(op);
  await waitFor(async () => {
    const now = await robots();
    return now.some((r) => {
      const b = before.find((x) => x.id === r.id);
      return b?.pose && r.pose && Math.hypot(r.pose.x - b.pose.x, r.pose.y - b.pose.y) > 0.05;
    });
  }, 15000, 'a robot moved more than 5 cm');
  await sleep(1500);
  await screenshot(page, '03-task-running');
  await waitFor(
    async () => (await page.$('[data-testid^=formation-][data-state=completed]')) ?? (await page.$('[data-testid^=task-][data-state=completed]')),
    120000,
    'the task completed',
  );
  await screenshot(page, '04-task-completed');
  const events = await page.textContent('[data-testid=events]');
  assert.match(events, /completed/);
});

test('e-stop stops the moving robots and shows it', async () => {
  await pickTask(5);
  await page.click('[data-testid=submit-task]');
  await waitFor(async () => (await robots()).some((r) => Math.abs(r.v) > 0.01), 15000, 'robots moving again');
  await page.click('[data-testid=estop]');
  await waitFor(() => page.isVisible('[data-testid=estop-banner]'), 2000, 'e-stop banner');
  await sleep(1000); // wheel lag and the 500 ms serial watchdog are both well inside this
  const a = await robots();
  await sleep(1500);
  const b = await robots();
  for (const r of b) {
    assert.equal(r.v, 0, `robot ${r.id} commanded v = 0`);
    assert.equal(r.omega, 0, `robot ${r.id} commanded ω = 0`);
    const p = a.find((x) => x.id === r.id).pose;
    const d = Math.hypot(r.pose.x - p.x, r.pose.y - p.y);
    assert.ok(d < 0.02, `robot ${r.id} moved ${d.toFixed(4)} m after the e-stop`);
  }
  assert.ok(await page.isVisible('[data-testid=estop-banner]'), 'the banner stays while engaged');
  await screenshot(page, '05-estop');
  await page.click('[data-testid=estop-clear]');
  await waitFor(() => page.isHidden('[data-testid=estop-banner]'), 5000, 'e-stop cleared');
});

test('pause, resume and completion from the formation controls', async () => {
  // Clearing the e-stop restarts nothing: the formation it paused waits for an operator.
  // Resume it from its card, then pause and resume it again.
  const sel = '[data-testid^=formation-][data-state=paused]';
  const held = await waitFor(() => page.$(sel), 5000, 'the formation still paused after the clear');
  const id = (await held.getAttribute('data-testid')).replace('formation-', '');
  const card = `[data-testid=formation-${id}]`;
  await sleep(1500);
  assert.equal(await page.getAttribute(card, 'data-state'), 'paused', 'clearing the e-stop restarted the formation');
  await page.click(`${card} [data-action=resume]`);
  await waitFor(async () => (await page.getAttribute(card, 'data-state')) === 'running', 5000, 'running after the operator resumes it');
  await page.click(`${card} [data-action=pause]`);
  await waitFor(async () => (await page.getAttribute(card, 'data-state')) === 'paused', 5000, 'paused');
  await sleep(500);
  const a = await robots();
  assert.ok(a.every((r) => r.v === 0), 'paused robots are commanded to stop');
  await page.click(`${card} [data-action=resume]`);
  await waitFor(async () => (await page.getAttribute(card, 'data-state')) === 'running', 5000, 'running after resume');
  await waitFor(async () => (await page.getAttribute(card, 'data-state')) === 'completed', 60000, 'completed after resume');
});

test('the camera view shows frames', async () => {
  await page.locator('[data-testid=camera]').scrollIntoViewIfNeeded();
  await waitFor(() => page.evaluate(() => window.convoy.cameraFrames() >= 5), 15000, 'five camera frames');
  const size = await page.evaluate(() => {
    const c = document.querySelector('[data-testid=camera]');
    return { w: c.width, h: c.height };
  });
  assert.ok(size.w >= 320 && size.h >= 180, `frame ${size.w}×${size.h}`);
  assert.match(await page.textContent('[data-testid=camera-status]'), /fps/);
  await screenshot(page, '06-camera');
  mkdirSync(SCREENSHOTS, { recursive: true });
  await page.locator('.camera-card').screenshot({ path: join(SCREENSHOTS, '06-camera-card.png') });
});

test('the runs page lists runs or explains why there are none', async () => {
  await page.goto(`${server.url}/#/runs`);
  await waitFor(async () => (await page.$('[data-testid=runs] .run-item')) ?? (await page.$('[data-testid=runs] .empty')), 10000, 'runs list or empty state');
  if (await page.$('[data-testid=runs] .run-item')) {
    // A server with run recordings (issue 6): the runs of the tasks above, replotted.
    await waitFor(async () => (await page.$$('[data-testid=run-charts] .uplot')).length >= 3, 10000, 'recorded signals plotted');
    const href = await page.getAttribute('[data-testid=csv-download]', 'href');
    const csv = await (await fetch(new URL(href, server.url))).text();
    assert.match(csv.split('\n')[0], /^t,/, 'CSV header starts with t');
    assert.ok(csv.trim().split('\n').length > 10, 'CSV has samples');
  }
  await screenshot(page, '07-runs');
  await page.goto(`${server.url}/#/`);
});

test('a lost connection shows a banner and the page reconnects by itself', async () => {
  await waitFor(async () => (await page.textContent('[data-testid=conn]')) === 'live', 10000, 'live again');
  const url = server.url;
  await server.stop();
  await waitFor(() => page.isVisible('[data-testid=banner]'), 10000, 'connection banner');
  assert.match(await page.textContent('[data-testid=banner]'), /Connection lost — reconnecting/);
  await screenshot(page, '08-connection-lost');
  server = await startServer({ port: Number(new URL(url).port) });
  await waitFor(() => page.isHidden('[data-testid=banner]'), 20000, 'banner gone after reconnect');
  assert.equal(await page.textContent('[data-testid=conn]'), 'live');
  await waitFor(async () => (await robots()).filter((r) => r.pose).length === 4, 10000, 'robots back');
});
