// Browser tests of the dashboard against a real `convoy serve` (embedded simulated
// warehouse: four simulated robots on ptys, simulated camera, real detector, control loop
// and serial link), in Debian's Chromium. Screenshots go to artifacts/screenshots/.
//
//   cargo build --release --bin convoy && (cd web && npm run build && npm test)

import assert from 'node:assert/strict';
import { after, before, test } from 'node:test';
import { mkdirSync } from 'node:fs';
import { join } from 'node:path';
import { SCREENSHOTS, launchBrowser, screenshot, serveDist, sleep, startServer, waitFor } from './harness.mjs';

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

/** POSTs a JSON body to the server's API; returns the parsed reply (throws on an error). */
async function api(path, body) {
  const res = await fetch(`${server.url}/api/v1${path}`, {
    method: 'POST',
    headers: body === undefined ? {} : { 'content-type': 'application/json' },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const text = await res.text();
  if (!res.ok) throw new Error(`POST ${path}: ${res.status} ${text}`);
  return text ? JSON.parse(text) : null;
}

/** The robot table's status cell of robot `id`. */
const statusOf = (id) => page.textContent(`[data-testid=robots] tr[data-robot="${id}"] td.status`);

/** The operator banner's text ('' while hidden). */
const alertsText = async () => ((await page.isVisible('[data-testid=alerts]')) ? await page.textContent('[data-testid=alerts]') : '');

/** Layout figures of `p`: page width, E-STOP box, map-name and robot-table boxes. */
const layout = (p) =>
  p.evaluate(() => {
    const box = (sel) => {
      const el = document.querySelector(sel);
      if (!el) return null;
      const r = el.getBoundingClientRect();
      return { left: r.left, right: r.right, top: r.top, bottom: r.bottom, width: r.width, height: r.height };
    };
    const name = document.querySelector('[data-testid=map-name]');
    return {
      scrollWidth: document.documentElement.scrollWidth,
      innerWidth,
      innerHeight,
      estop: box('[data-testid=estop]'),
      header: box('.topbar'),
      mapName: box('[data-testid=map-name]'),
      mapNameLine: name ? parseFloat(getComputedStyle(name).lineHeight) || 20 : 0,
      table: box('.table-scroll'),
    };
  });

/** Starts a task of `dist` steps through the UI and waits until its formation runs and one
 * of its robots moves; returns the task's id and its formation's id and members. */
async function runTask(dist) {
  const known = await page.evaluate(() => [...window.convoy.store.tasks.keys()]);
  await pickTask(dist);
  await page.click('[data-testid=submit-task]');
  const t = await waitFor(
    () =>
      page.evaluate((old) => {
        const s = window.convoy.store;
        const task = [...s.tasks.values()].find((t) => !old.includes(t.id) && t.state === 'running' && t.formationId !== null);
        const f = task && s.formations.get(task.formationId);
        return f && f.state === 'running' ? { task: task.id, id: f.id, members: f.members } : null;
      }, known),
    20000,
    'the new task running',
  );
  const before = (await robots()).filter((r) => t.members.includes(r.id));
  await waitFor(async () => {
    const now = await robots();
    return before.some((b) => {
      const r = now.find((x) => x.id === b.id);
      return b.pose && r?.pose && Math.hypot(r.pose.x - b.pose.x, r.pose.y - b.pose.y) > 0.03;
    });
  }, 20000, 'a robot of the new task moving');
  return t;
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

test('a hidden marker makes an idle robot read lost with its pose age; the banner names it and goes when it is seen again; the e-stop reads estopped', async () => {
  const row = (id) => `[data-testid=robots] tr[data-robot="${id}"]`;
  await waitFor(async () => {
    for (const r of await robots()) if ((await statusOf(r.id)) !== 'idle') return false;
    return true;
  }, 10000, 'every robot idle');
  assert.equal(await alertsText(), '', 'no banner while nothing is wrong');
  const id = (await robots())[0].id;
  await api('/sim/faults', { kind: 'hide_marker', robot_id: Number(id), duration_s: 4 });
  await waitFor(async () => (await statusOf(id)) === 'lost', 3000, `robot ${id} reading lost in the table`);
  assert.match(await page.textContent(`${row(id)} td.why`), /^pose \d+\.\d s old$/, 'the table says how old its pose is');
  await waitFor(() => page.evaluate((r) => window.convoy.robotMarks()[r] === 'lost', id), 3000, `robot ${id} drawn as lost on the map`);
  const lostLine = '[data-testid=alerts-list] li[data-kind=lost]';
  await waitFor(async () => (await page.isVisible(lostLine)) && new RegExp(`^Robot ${id} lost: the camera does not see its marker`).test((await page.textContent(lostLine)).trim()), 3000, 'the banner naming the lost robot');
  for (const r of await robots()) if (r.id !== id) assert.equal(await statusOf(r.id), 'idle', `robot ${r.id} still idle`);
  await screenshot(page, '02-idle-robot-lost');
  // Seen again: idle, and the banner is gone (nothing else needs a person).
  await waitFor(async () => (await statusOf(id)) === 'idle', 10000, `robot ${id} idle again`);
  await waitFor(() => page.isHidden('[data-testid=alerts]'), 3000, 'the banner gone');
  assert.equal(await page.textContent(`${row(id)} td.why`), '—');
  // The e-stop holds every robot: each reads estopped and the banner names them.
  await page.click('[data-testid=estop]');
  await waitFor(async () => {
    for (const r of await robots()) if ((await statusOf(r.id)) !== 'estopped') return false;
    return true;
  }, 3000, 'every robot estopped');
  await waitFor(async () => /Emergency stop active — robots 1, 2, 3 and 4 are held at zero wheel speed/.test(await alertsText()), 3000, 'the e-stop line naming the robots');
  await page.click('[data-testid=estop-clear]');
  await waitFor(async () => (await statusOf(id)) === 'idle', 3000, 'idle after the clear');
  await waitFor(() => page.isHidden('[data-testid=alerts]'), 3000, 'the banner gone after the clear');
});

test('phone, tablet and desktop widths: no sideways scroll, E-STOP on screen, map name on one line', async () => {
  const p = await browser.newPage();
  try {
    for (const [width, height] of [[390, 844], [360, 740], [768, 1024], [1400, 900]]) {
      await p.setViewportSize({ width, height });
      await p.goto(server.url);
      await waitFor(async () => (await p.textContent('[data-testid=conn]')) === 'live', 10000, `live at ${width}×${height}`);
      await waitFor(async () => (await p.$$('[data-testid=robots] tbody tr[data-robot]')).length === 4, 5000, 'four table rows');
      await waitFor(async () => ((await p.textContent('[data-testid=map-name]')) ?? '').length > 0, 5000, 'map name');
      const l = await layout(p);
      const at = `at ${width}×${height}`;
      assert.ok(l.scrollWidth <= l.innerWidth, `page ${l.scrollWidth} px wide ${at}`);
      assert.ok(l.estop.left >= 0 && l.estop.right <= l.innerWidth && l.estop.top >= 0 && l.estop.bottom <= l.innerHeight, `E-STOP ${JSON.stringify(l.estop)} inside the viewport ${at}`);
      assert.ok(l.header.right <= l.innerWidth, `header ends at ${l.header.right} ${at}`);
      assert.ok(l.mapName.height <= l.mapNameLine * 1.5, `map name ${l.mapName.height} px high (one line is ${l.mapNameLine}) ${at}`);
      assert.ok(l.table.right <= l.innerWidth + 0.5, `robots table scrolls inside its card ${at} (ends at ${l.table.right})`);
      // The map keeps its proportions (no empty bands above and below it) unless capped.
      const fit = await p.evaluate(() => {
        const m = window.convoy.store.map;
        const r = document.querySelector('[data-testid=map]').getBoundingClientRect();
        return { map: m.width / m.height, canvas: r.width / r.height, capped: r.height >= innerHeight * 0.75 - 1 };
      });
      if (!fit.capped) assert.ok(Math.abs(fit.canvas / fit.map - 1) < 0.03, `map canvas ${fit.canvas.toFixed(2)} vs map ${fit.map.toFixed(2)} ${at}`);
      // Station names read whole at every width (a phone's cells are narrower than "park-1").
      const labels = await p.evaluate(() => window.convoy.stationLabels());
      const names = await p.evaluate(() => window.convoy.store.map.stations.map((s) => s.name));
      assert.ok(names.length > 0, 'the map has stations');
      for (const n of names) assert.equal(labels[n], n, `station ${n} labelled whole ${at}`);
      // The E-STOP works by touch at this width: a tap engages it, the clear releases it.
      if (width === 390) {
        // The camera card is below the fold here: the stream is paused and says why.
        await waitFor(async () => (await p.textContent('[data-testid=camera-placeholder]')) === 'Paused while off-screen', 3000, 'camera paused while off-screen');
        await p.click('[data-testid=estop]');
        await waitFor(() => p.isVisible('[data-testid=estop-banner]'), 3000, 'e-stop shown on the phone');
        const l2 = await layout(p);
        assert.ok(l2.scrollWidth <= l2.innerWidth, `page ${l2.scrollWidth} px wide with the e-stop engaged`);
        await screenshot(p, `09-phone-${width}-estop`);
        await p.click('[data-testid=estop-clear]');
        await waitFor(() => p.isHidden('[data-testid=estop-banner]'), 5000, 'e-stop cleared on the phone');
      }
      await screenshot(p, `09-width-${width}`, { fullPage: width < 800 });
    }
  } finally {
    await p.close();
  }
});

test('a chart without samples says so; tick labels never read -0', async () => {
  // Without a server (dist only) no robot reports: every chart says it has no samples.
  const dist = await serveDist();
  const p = await browser.newPage();
  try {
    await p.goto(dist.url);
    await waitFor(async () => (await p.$$('[data-testid=plots] .uplot')).length === 3, 5000, 'three charts');
    await waitFor(async () => {
      const notes = await p.$$eval('[data-testid=chart-empty]', (els) => els.filter((e) => !e.hidden).map((e) => e.textContent));
      return notes.length === 3 && notes.every((t) => /no samples yet/.test(t));
    }, 5000, 'three "no samples yet" notes');
  } finally {
    await p.close();
    await dist.stop();
  }
  // On the live page every chart has samples (the note is hidden) and no label is "-0".
  await waitFor(async () => (await page.$$eval('[data-testid=chart-empty]', (els) => els.filter((e) => !e.hidden).length)) === 0, 5000, 'charts with samples');
  await waitFor(async () => Object.keys(await page.evaluate(() => window.convoy.plotTicks())).length === 3, 5000, 'tick labels drawn');
  // Labels say the value of their split: a 0.25 spacing keeps its second decimal.
  const labelled = await page.evaluate(() => [
    window.convoy.tickLabels([0, 0.25, 0.5, 0.75, 1], 0.25),
    window.convoy.tickLabels([0, 2.5, 5, 7.5], 2.5),
    window.convoy.tickLabels([-0.1, -1e-12, 0.1], 0.1),
    window.convoy.tickLabels([0, 20, 40], 20),
  ]);
  assert.deepEqual(labelled, [
    ['0.00', '0.25', '0.50', '0.75', '1.00'],
    ['0.0', '2.5', '5.0', '7.5'],
    ['-0.1', '0.0', '0.1'],
    ['0', '20', '40'],
  ]);
  const ticks = await page.evaluate(() => window.convoy.plotTicks());
  for (const [title, labels] of Object.entries(ticks)) {
    assert.ok(labels.length > 0, `${title} has tick labels`);
    assert.equal(new Set(labels).size, labels.length, `${title}: no two ticks read the same (${labels.join(', ')})`);
    for (const t of labels) assert.doesNotMatch(String(t), /^-0(\.0*)?$/, `${title} tick "${t}"`);
    // Robots standing still read 0: a band around it, not uPlot's 0–100 placeholder axis.
    assert.ok(!labels.map(String).includes('100'), `${title} ticks ${labels.join(', ')}`);
  }
});

test('a task submitted through the UI previews its route, runs and completes; robots move', async () => {
  const before = await robots();
  const { goal } = await pickTask(6);
  await page.click('[data-testid=preview]');
  await waitFor(async () => /Route \S+: \d+ cells/.test(await page.textContent('[data-testid=route-info]')), 5000, 'route preview');
  const preview = await page.evaluate(() => window.convoy.store.preview);
  assert.ok(preview.cells.length >= 7, 'a route of at least 7 cells');
  assert.deepEqual(preview.cells[preview.cells.length - 1], goal);
  // The preview is a dry run: no route holds its cells.
  const reserved = await (await fetch(`${server.url}/api/v1/routes`)).json();
  const key = (cells) => JSON.stringify(cells.map((c) => (Array.isArray(c) ? c : [c.x, c.y])));
  assert.ok(!reserved.some((r) => key(r.cells) === key(preview.cells)), 'the previewed route is not reserved');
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

test('a robot whose marker is hidden reads lost (table, map, banner); its stalled task shows BLOCKED with the reason', async () => {
  const f = await runTask(6);
  const task = { id: f.task };
  const lost = f.members[0];
  // The plots follow a moving robot until the operator picks one.
  await waitFor(() => page.evaluate((m) => m.includes(window.convoy.store.selectedRobot), f.members), 5000, 'the plots showing a robot of the moving formation');
  const ticks = await page.evaluate(() => window.convoy.plotTicks());
  for (const labels of Object.values(ticks)) for (const t of labels) assert.doesNotMatch(String(t), /^-0(\.0*)?$/);
  await api('/sim/faults', { kind: 'hide_marker', robot_id: Number(lost), duration_s: 18 });
  await waitFor(async () => (await statusOf(lost)) === 'lost', 5000, `robot ${lost} reading lost in the table`);
  assert.notEqual(await statusOf(lost), 'online');
  await waitFor(() => page.evaluate((id) => window.convoy.robotMarks()[id] === 'lost', lost), 3000, `robot ${lost} drawn as lost on the map`);
  // The member it holds reads blocked, in the table and on the map.
  const held = f.members.find((m) => m !== lost);
  if (held) {
    await waitFor(async () => (await statusOf(held)) === 'blocked', 3000, `robot ${held} reading blocked in the table`);
    await waitFor(() => page.evaluate((id) => window.convoy.robotMarks()[id] === 'blocked', held), 3000, `robot ${held} drawn as blocked on the map`);
  }
  await waitFor(async () => new RegExp(`robot ${lost} lost`, 'i').test(await alertsText()), 3000, 'the banner naming the lost robot');
  const card0 = `[data-testid=task-${task.id}]`;
  await waitFor(async () => new RegExp(`robot ${lost} lost`).test((await page.textContent(`${card0} [data-testid=op-trouble]`)) ?? ''), 3000, 'the task card naming the lost robot');
  // The progress watchdog (10 s without ground gained) blocks the task with the reason.
  const card = `[data-testid=task-${task.id}]`;
  await waitFor(async () => (await page.getAttribute(card, 'data-state')) === 'blocked', 20000, `task ${task.id} blocked`);
  assert.equal((await page.textContent(`${card} .state`)).trim().toLowerCase(), 'blocked');
  assert.equal(await page.$(`${card} .state-running`), null, 'no RUNNING badge on a blocked task');
  const reason = await page.textContent(`[data-testid=task-${task.id}-reason]`);
  assert.ok(reason.trim().length > 5, `a reason is shown (${reason})`);
  await waitFor(async () => new RegExp(`Task ${task.id} blocked`).test(await alertsText()), 3000, 'the banner naming the blocked task');
  await screenshot(page, '10-lost-blocked');
  // The marker is seen again: the robot is no longer lost, and the banner forgets it.
  await waitFor(async () => (await statusOf(lost)) !== 'lost', 20000, `robot ${lost} seen again`);
  await waitFor(async () => !new RegExp(`robot ${lost} lost`, 'i').test(await alertsText()), 3000, 'the banner without the lost robot');
  if (!/completed|failed|aborted/.test(await page.getAttribute(card, 'data-state'))) await page.click(`${card} [data-action=cancel]`);
  await waitFor(async () => /completed|failed|aborted/.test(await page.getAttribute(card, 'data-state')), 15000, `task ${task.id} ended`);
});

test('a robot whose serial link is cut reads offline in the table, on the map and in the banner', async () => {
  const id = (await robots()).find((r) => r.online).id;
  await api('/sim/faults', { kind: 'cut_link', robot_id: Number(id) });
  try {
    await waitFor(async () => (await statusOf(id)) === 'offline', 10000, `robot ${id} reading offline`);
    await waitFor(() => page.evaluate((r) => window.convoy.robotMarks()[r] === 'offline', id), 3000, `robot ${id} drawn as offline`);
    await waitFor(async () => new RegExp(`robot ${id} offline`, 'i').test(await alertsText()), 3000, 'the banner naming the offline robot');
    await screenshot(page, '11-offline');
  } finally {
    await api('/sim/faults', { kind: 'restore_link', robot_id: Number(id) });
  }
  await waitFor(async () => !['offline', 'lost'].includes(await statusOf(id)), 15000, `robot ${id} back online`);
});

test('clearing the e-stop leaves the formation paused; Resume all starts it again', async () => {
  // Let robots that finished a task reach their parking places first.
  await sleep(3000);
  const f = await runTask(5);
  // The legend names the formation's colour.
  await waitFor(() => page.$(`[data-testid=route-legend] [data-formation="${f.id}"]`), 3000, 'the formation in the map legend');
  await page.click('[data-testid=estop]');
  await waitFor(() => page.isVisible('[data-testid=estop-banner]'), 2000, 'e-stop banner');
  assert.match(await alertsText(), /Emergency stop active/);
  // Every robot reads e-stopped in the table and on the map; the task card says why it waits.
  for (const r of await robots()) {
    await waitFor(async () => (await statusOf(r.id)) === 'estopped', 3000, `robot ${r.id} reading e-stopped in the table`);
    await waitFor(() => page.evaluate((id) => window.convoy.robotMarks()[id] === 'estopped', r.id), 3000, `robot ${r.id} drawn e-stopped on the map`);
  }
  await waitFor(async () => /paused by the e-stop/.test((await page.textContent(`[data-testid=task-${f.task}]`)) ?? ''), 3000, `task ${f.task}'s card saying the e-stop paused it`);
  await page.click('[data-testid=estop-clear]');
  await waitFor(() => page.isHidden('[data-testid=estop-banner]'), 5000, 'e-stop cleared');
  await waitFor(() => page.isVisible('[data-testid=resume-all]'), 3000, 'the Resume all button');
  assert.match(await alertsText(), new RegExp(`formation ${f.id} paused by the e-stop`, 'i'));
  await sleep(1500);
  const card = `[data-testid=formation-${f.id}]`;
  assert.equal(await page.getAttribute(card, 'data-state'), 'paused', 'clearing the e-stop restarted the formation');
  const still = await robots();
  for (const r of still.filter((r) => f.members.includes(r.id))) assert.equal(r.v, 0, `robot ${r.id} held after the clear`);
  await screenshot(page, '12-resume-all');
  await page.click('[data-testid=resume-all]');
  await waitFor(async () => (await page.getAttribute(card, 'data-state')) === 'running', 5000, 'running after Resume all');
  await waitFor(() => page.isHidden('[data-testid=resume-all]'), 3000, 'Resume all gone once nothing waits');
  await waitFor(async () => (await robots()).some((r) => f.members.includes(r.id) && Math.abs(r.v) > 0.01), 10000, 'the formation driving again');
  await waitFor(async () => (await page.getAttribute(card, 'data-state')) === 'completed', 90000, 'completed after Resume all');
});

test('the events panel groups waypoints per formation and keeps faults in view', async () => {
  const lines = () =>
    page.$$eval('[data-testid=events] li', (lis) => lis.map((li) => ({ kind: li.dataset.kind, text: li.textContent })));
  const all = await lines();
  const wp = all.filter((l) => l.kind === 'waypoint_reached');
  assert.ok(wp.length > 0, 'waypoint lines');
  for (const l of wp) assert.match(l.text, /formation \d+: waypoints? \d+(–\d+)? of \d+ reached/);
  assert.ok(wp.some((l) => /waypoints \d+–\d+/.test(l.text)), 'a run of several waypoints on one line');
  const raw = await page.evaluate(() => window.convoy.store.events.filter((e) => e.kind === 'waypoint_reached').length);
  assert.ok(raw > wp.length, `${raw} waypoint events on ${wp.length} lines`);
  // Two lines in a row never belong to one formation's uninterrupted run.
  for (let i = 1; i < all.length; i++) {
    if (all[i].kind === 'waypoint_reached' && all[i - 1].kind === 'waypoint_reached') {
      assert.notEqual(all[i].text.split(':')[0], all[i - 1].text.split(':')[0], 'consecutive waypoints of one formation on two lines');
    }
  }
  // The lost robot's fault from before is still in view, and alone under Problems.
  assert.ok(all.some((l) => l.kind === 'fault' && /pose_stale/.test(l.text)), 'the pose_stale fault still listed');
  await page.click('[data-testid=events-filter] [data-filter=problems]');
  const problems = await lines();
  assert.ok(problems.length > 0 && problems.every((l) => ['fault', 'aborted', 'estop_engaged', 'task_changed'].includes(l.kind)), JSON.stringify(problems.slice(0, 5)));
  assert.ok(problems.some((l) => /pose_stale/.test(l.text)));
  await screenshot(page, '13-events-problems');
  await page.click('[data-testid=events-filter] [data-filter=all]');
});

test('after a reload the events panel shows the history again, faults and waypoint runs included', async () => {
  const lines = () =>
    page.$$eval('[data-testid=events] li', (lis) => lis.map((li) => ({ kind: li.dataset.kind, text: li.textContent })));
  const before = await lines();
  assert.ok(before.some((l) => l.kind === 'fault' && /pose_stale/.test(l.text)), 'a fault before the reload');
  await page.reload();
  await waitFor(() => page.evaluate(() => window.convoy.store.frames > 0), 15000, 'telemetry after the reload');
  const after = await waitFor(async () => {
    const ls = await lines();
    return ls.some((l) => l.kind === 'fault') && ls.some((l) => l.kind === 'waypoint_reached') ? ls : null;
  }, 10000, 'the event history after the reload');
  assert.ok(after.some((l) => l.kind === 'fault' && /pose_stale/.test(l.text)), 'the pose_stale fault is back');
  assert.ok(after.some((l) => l.kind === 'completed'), 'a completed formation is back');
  for (const l of after.filter((x) => x.kind === 'waypoint_reached')) assert.match(l.text, /formation \d+: waypoints? \d+(–\d+)? of \d+ reached/);
  assert.ok(after.some((l) => /waypoints \d+–\d+/.test(l.text)), 'waypoint runs on one line each');
  // Read from the server's log (with its ids), each event once.
  const events = await page.evaluate(() => window.convoy.store.events.map((e) => ({ key: e.key, logId: e.logId })));
  assert.ok(events.filter((e) => e.logId !== null).length > 10, 'events from the log');
  assert.equal(new Set(events.map((e) => e.key)).size, events.length, 'no event twice');
  // Under Problems the fault stays in view.
  await page.click('[data-testid=events-filter] [data-filter=problems]');
  assert.ok((await lines()).some((l) => /pose_stale/.test(l.text)));
  await page.click('[data-testid=events-filter] [data-filter=all]');
  await screenshot(page, '13-events-after-reload');
});

test('an offset outside the range the OpenAPI document states is flagged before submitting', async () => {
  const offset = '[data-testid=offset]';
  await waitFor(async () => (await page.getAttribute(offset, 'min')) === '0.15', 10000, 'the offset limits from the OpenAPI document');
  assert.equal(await page.getAttribute(offset, 'max'), '2');
  const posts = [];
  const onRequest = (r) => {
    if (r.method() === 'POST' && new URL(r.url()).pathname === '/api/v1/tasks') posts.push(r.url());
  };
  page.on('request', onRequest);
  await pickTask(6);
  await page.fill(offset, '0.05');
  assert.equal(await page.getAttribute(offset, 'aria-invalid'), 'true');
  assert.ok(await page.isVisible('[data-testid=offset-error]'), 'the message is shown while typing');
  assert.match(await page.textContent('[data-testid=offset-error]'), /Offset must be between 0\.15 and 2 m/);
  await page.click('[data-testid=submit-task]');
  await sleep(500);
  assert.deepEqual(posts, [], 'nothing was submitted');
  await screenshot(page, '14-offset-flagged');
  await page.fill(offset, '0.3');
  assert.equal(await page.getAttribute(offset, 'aria-invalid'), 'false');
  assert.ok(!(await page.isVisible('[data-testid=offset-error]')), 'the message goes once the value fits');
  page.off('request', onRequest);
  await page.click('[data-testid=clear-task]');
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
  // Enlarged, the image fills most of the window; Esc returns it to its card.
  const small = await page.locator('[data-testid=camera]').boundingBox();
  await page.click('[data-testid=camera-enlarge]');
  await waitFor(async () => {
    const big = await page.locator('[data-testid=camera]').boundingBox();
    const card = await page.locator('.camera-card').boundingBox();
    const vp = page.viewportSize();
    // The image grows in both directions (a card collapsed to its header once passed on
    // width alone), and the card covers the window.
    return (
      big.width > small.width * 1.3 &&
      big.height > small.height * 1.3 &&
      (big.width > vp.width * 0.8 || big.height > vp.height * 0.7) &&
      card.height > vp.height * 0.8
    );
  }, 3000, 'the camera enlarged');
  await screenshot(page, '06-camera-enlarged');
  await page.keyboard.press('Escape');
  await waitFor(async () => Math.abs((await page.locator('[data-testid=camera]').boundingBox()).width - small.width) < 2, 3000, 'the camera back in its card');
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
    const runId = /runs\/(\d+)\//.exec(href)[1];
    assert.equal(await page.getAttribute('[data-testid=csv-download]', 'download'), `convoy-run-${runId}.csv`);
    const res = await fetch(new URL(href, server.url));
    assert.equal(res.headers.get('content-disposition'), `attachment; filename="convoy-run-${runId}.csv"`);
    const csv = await res.text();
    assert.match(csv.split('\n')[0], /^t \[s\],r\d+_x \[m\],/, 'CSV header starts with t and its unit');
    assert.ok(csv.trim().split('\n').length > 10, 'CSV has samples');
    // The charts run on the run's own time, the command after the safety stage beside the
    // controller's.
    const charts = await page.evaluate(() => window.convoy.runCharts());
    assert.ok(charts.length >= 3, 'charts of the shown run');
    for (const c of charts) assert.ok(c.t0 === 0 && c.t1 > 0, `${c.title}: time from 0 (${c.t0}..${c.t1})`);
    const velocities = charts.find((c) => c.title.startsWith('Velocities'));
    assert.deepEqual(velocities.labels, ['v [m/s]', 'v after safety [m/s]', 'ω [rad/s]', 'ω after safety [rad/s]']);
  }
  await screenshot(page, '07-runs');
  await page.goto(`${server.url}/#/`);
});

test('the runs page: newest first, runs of a task under it, labels with units, why each run ended', async () => {
  // One run aborted on purpose, so there is a reason to show.
  await page.goto(`${server.url}/#/`);
  await waitFor(() => page.evaluate(() => window.convoy.store.frames > 0), 15000, 'telemetry');
  const { start, goal } = await pickTask(3);
  await page.click('[data-testid=clear-task]');
  const route = await api('/routes', { start: [start.x, start.y], goal: [goal.x, goal.y] });
  const map = await page.evaluate(() => ({ ...window.convoy.store.map, blocked: [] }));
  const standing = (await robots()).find((r) => r.pose && (({ x, y }) => x === start.x && y === start.y)(cellOf(map, r.pose)));
  assert.ok(standing, 'the robot on the start cell');
  const f = await api('/formations', { route_id: route.id, members: [{ robot_id: Number(standing.id) }] });
  await api(`/formations/${f.id}/start`);
  await sleep(1500);
  await api(`/formations/${f.id}/abort`);
  await sleep(800);

  await page.goto(`${server.url}/#/runs`);
  await waitFor(async () => (await page.$$('[data-testid=runs] .run-item')).length > 0, 10000, 'the run list');
  const runs = await (await fetch(`${server.url}/api/v1/runs`)).json();
  const started = new Map(runs.map((r) => [String(r.id), r.started_ms]));
  const groups = await page.$$eval('[data-testid=runs] .run-group', (gs) =>
    gs.map((g) => ({
      task: g.dataset.task,
      head: g.querySelector('.run-group-head')?.textContent ?? '',
      runs: [...g.querySelectorAll('.run-item')].map((b) => ({ id: b.dataset.run, state: b.dataset.state, text: b.textContent, why: b.querySelector('.run-why').textContent })),
    })),
  );
  assert.equal(groups.reduce((n, g) => n + g.runs.length, 0), runs.length, 'every run listed once');
  // Newest first: inside each group, and groups by their newest run.
  const newestOf = (g) => started.get(g.runs[0].id);
  for (let i = 1; i < groups.length; i++) assert.ok(newestOf(groups[i - 1]) >= newestOf(groups[i]), 'groups newest first');
  for (const g of groups) {
    for (let i = 1; i < g.runs.length; i++) assert.ok(started.get(g.runs[i - 1].id) >= started.get(g.runs[i].id), `runs of task ${g.task} newest first`);
    // Runs of one task are all in its group.
    if (g.task) {
      assert.equal(g.head.split(' ·')[0], `Task ${g.task}`);
      const ofTask = runs.filter((r) => String(r.task_id) === g.task).map((r) => String(r.id)).sort();
      assert.deepEqual(g.runs.map((r) => r.id).sort(), ofTask, `the runs of task ${g.task} together`);
    }
    for (const r of g.runs) {
      assert.ok(r.why.length > 5, `run ${r.id} says why it ended: ${r.text}`);
      // The reason the server kept with the run is the one shown.
      const kept = runs.find((x) => String(x.id) === r.id)?.reason;
      if (kept) assert.ok(r.why.toLowerCase().includes(kept.toLowerCase().replace(/\.$/, '')), `run ${r.id}: "${r.why}" shows "${kept}"`);
    }
  }
  const all = groups.flatMap((g) => g.runs);
  const done = all.find((r) => r.state === 'completed');
  assert.ok(done, 'a completed run');
  assert.match(done.why, /reached the end of the route/);
  const mine = runs.find((r) => r.formation_id === f.id);
  assert.ok(mine, `a run of formation ${f.id}`);
  const item = all.find((r) => r.id === String(mine.id));
  assert.equal(item.state, 'aborted');
  assert.match(item.why, /^Aborted by request\.$/);

  // Its summary: labels in words, values with units.
  await page.click(`[data-testid=runs] .run-item[data-run="${mine.id}"]`);
  await waitFor(async () => (await page.textContent('[data-testid=run-detail] h2')).startsWith(`Run ${mine.id}`), 5000, 'the run shown');
  const rows = Object.fromEntries(
    await page.$$eval('[data-testid=run-summary] > div', (ds) => ds.map((d) => [d.querySelector('dt').textContent, d.querySelector('dd').textContent])),
  );
  assert.equal(rows['Outcome'], 'Aborted');
  assert.equal(rows['Why it ended'], 'Aborted by request.');
  assert.match(rows['Duration'], /^\d+\.\d s$/);
  assert.match(rows['Min. pair distance'], /^(\d+\.\d{3} m|—)$/);
  assert.equal(rows['Formation'], String(f.id));
  for (const raw of Object.keys(rows)) assert.doesNotMatch(raw, /_/, `a label in words: ${raw}`);
  await screenshot(page, '07-runs-grouped');
  // A plot enlarges on a click and closes with Esc.
  const png = await page.$('[data-testid=run-pngs] a');
  if (png) {
    await png.click();
    await waitFor(() => page.isVisible('[data-testid=plot-overlay] img'), 3000, 'the enlarged plot');
    await page.keyboard.press('Escape');
    await waitFor(async () => !(await page.$('[data-testid=plot-overlay]')), 3000, 'the plot closed');
  }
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

test('with --token and protect_reads the dashboard signs in, drives a task and shows the camera', async () => {
  const TOKEN = 'op-s3cret/1';
  const secured = await startServer({ args: ['--token', TOKEN], config: '[auth]\nprotect_reads = true\n' });
  const main = page;
  // A new tab: its own sessionStorage, so no token yet.
  const p = await browser.newPage();
  const errors = [];
  p.on('pageerror', (e) => errors.push(String(e)));
  try {
    await p.goto(secured.url);
    await waitFor(() => p.isVisible('[data-testid=signin]'), 10000, 'the sign-in');
    await screenshot(p, '14-signin');
    await p.fill('[data-testid=signin-token]', 'wrong');
    await p.click('[data-testid=signin-submit]');
    await waitFor(
      async () => (await p.isVisible('[data-testid=signin]')) && /refused/.test(await p.textContent('[data-testid=signin-note]')),
      10000,
      'the wrong token refused',
    );
    await p.fill('[data-testid=signin-token]', TOKEN);
    await p.click('[data-testid=signin-submit]');
    await waitFor(() => p.isHidden('[data-testid=signin]'), 5000, 'the sign-in gone');
    await waitFor(async () => (await p.textContent('[data-testid=conn]')) === 'live', 15000, 'telemetry live with ?token=');
    await waitFor(() => p.evaluate(() => window.convoy.store.map !== null), 10000, 'map loaded');
    page = p;
    await waitFor(async () => (await robots()).filter((r) => r.pose).length === 4, 10000, 'four robots with poses');
    await p.locator('[data-testid=camera]').scrollIntoViewIfNeeded();
    await waitFor(() => p.evaluate(() => window.convoy.cameraFrames() >= 3), 15000, 'camera frames with ?token=');
    // A task through the UI: the POST carries the token.
    const t = await runTask(4);
    const res = await fetch(`${secured.url}/api/v1/tasks/${t.task}`, { headers: { authorization: `Bearer ${TOKEN}` } });
    assert.equal(res.status, 200);
    assert.match((await res.json()).state, /running|completed/);
    assert.equal((await fetch(`${secured.url}/api/v1/tasks/${t.task}`)).status, 401, 'reads are protected');
    await screenshot(p, '15-signed-in-task');
    // The token is kept for the browser session: a reload does not ask again.
    await p.reload();
    await waitFor(async () => (await p.textContent('[data-testid=conn]')) === 'live', 15000, 'live after reload');
    assert.ok(await p.isHidden('[data-testid=signin]'), 'no sign-in after a reload');
    assert.equal(await p.evaluate(() => sessionStorage.getItem('convoy.token')), TOKEN);
  } finally {
    page = main;
    await p.close();
    await secured.stop();
  }
  assert.deepEqual(errors, []);
});
