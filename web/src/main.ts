// Entry point: wires the store to the telemetry socket and REST polling, and the views to
// the store. Pages: `#/` (live) and `#/runs`.

import './style.css';
import { ApiError, get, post, wsUrl } from './api';
import { onSignIn } from './auth';
import { CameraView } from './camera';
import { EventsPanel, loadEventHistory } from './events';
import { MapRenderer } from './mapview';
import { LivePlots, tickLabels } from './plots';
import { RobotTable } from './robots';
import { RunsPage } from './runs';
import { startBench } from './bench';
import { ReconnectingSocket, type SocketState } from './socket';
import { store } from './store';
import { TaskPanel } from './tasks';
import { alerts, estopPausedFormations } from './status';
import { handleTelemetry } from './telemetry';
import { mapView, robotView } from './wire';

const $ = <T extends HTMLElement>(id: string): T => {
  const el = document.getElementById(id);
  if (!el) throw new Error(`#${id} missing from index.html`);
  return el as T;
};

/** Shows a short-lived message in the corner. */
function toast(msg: string, kind: 'ok' | 'error' = 'ok'): void {
  const t = document.createElement('div');
  t.className = `toast ${kind}`;
  t.textContent = msg;
  $('toasts').appendChild(t);
  window.setTimeout(() => t.remove(), kind === 'error' ? 6000 : 3000);
}

const renderer = new MapRenderer($<HTMLCanvasElement>('map'), store);
const plots = new LivePlots($('plots'), $('plot-tabs'), store);
const table = new RobotTable($<HTMLTableSectionElement>('robot-rows'), store);
const tasks = new TaskPanel($('task-form'), $('ops'), store, toast);
const camera = new CameraView($<HTMLCanvasElement>('camera'), $('camera-status'), $('camera-placeholder'));
const runs = new RunsPage($('runs'), $('run-detail'));
new EventsPanel($('events'), $('events-filter'), store);

renderer.onClick = (cell, robot) => {
  if (tasks.mapClick(cell)) return;
  if (robot) store.select(robot);
};
tasks.onPickMode = (m) => {
  renderer.pickHint = m;
  $('pick-hint').textContent = m ? `Click the ${m === 'start' ? 'start' : 'goal'} cell` : '';
  $('map').classList.toggle('picking', m !== null);
};
store.on('select', () => table.render());

// The map legend names the colour of each formation under way (its route and robots).
let legendKey = '';
function renderRouteLegend(): void {
  const entries = renderer.formationColours();
  const key = JSON.stringify(entries);
  if (key === legendKey) return;
  legendKey = key;
  $('route-legend').replaceChildren(
    ...entries.map((e) => {
      const span = document.createElement('span');
      span.className = 'inline';
      span.dataset.formation = e.id;
      const sw = document.createElement('i');
      sw.className = 'sw';
      sw.style.background = e.colour;
      span.append(sw, `formation ${e.id}`);
      return span;
    }),
  );
}
store.on('formations', renderRouteLegend);
store.on('routes', renderRouteLegend);

// ---- connection state ------------------------------------------------------------------

let bannerTimer = 0;
function showConnection(s: SocketState): void {
  const pill = $('conn');
  const banner = $('banner');
  window.clearInterval(bannerTimer);
  if (s.kind === 'open') {
    pill.textContent = 'live';
    pill.className = 'pill ok';
    banner.hidden = true;
    return;
  }
  pill.textContent = s.kind === 'connecting' && s.attempt === 0 ? 'connecting…' : 'offline';
  pill.className = s.kind === 'connecting' && s.attempt === 0 ? 'pill' : 'pill bad';
  if (s.kind === 'waiting') {
    const tick = (): void => {
      const secs = Math.max(0, Math.ceil((s.retryAt - performance.now()) / 1000));
      banner.textContent = `Connection lost — reconnecting in ${secs} s (attempt ${s.attempt}). Robots keep their last safe state on the server.`;
    };
    tick();
    bannerTimer = window.setInterval(tick, 250);
    banner.hidden = false;
  } else if (s.attempt > 0) {
    banner.textContent = `Connection lost — reconnecting now (attempt ${s.attempt})…`;
    banner.hidden = false;
  }
}

let wasOpen = false;
let lastFrameAt = 0;
function onSocketState(s: SocketState): void {
  showConnection(s);
  if (s.kind === 'open') {
    if (wasOpen) toast('Reconnected', 'ok');
    wasOpen = true;
    void loadStatic();
  }
}

// ---- REST ------------------------------------------------------------------------------

/** Whether the form has its limits from the server's OpenAPI document. */
let limitsLoaded = false;

async function loadStatic(): Promise<void> {
  try {
    const m = mapView(await get('/map'));
    store.setMap(m);
  } catch (e) {
    toast(`Map not loaded: ${e instanceof ApiError ? e.message : String(e)}`, 'error');
  }
  await pollRobots();
  await tasks.refresh();
  await loadEventHistory(store);
  if (!limitsLoaded) {
    try {
      tasks.applyLimits(await get('/openapi.json'));
      limitsLoaded = true;
    } catch {
      // Without the document the server still checks every field when the task is sent.
    }
  }
}

async function pollRobots(): Promise<void> {
  // Telemetry carries everything the table needs; REST is the fallback while it is silent.
  if (store.frames > 0 && performance.now() - lastFrameAt < 2000) {
    tasks.renderRobots();
    return;
  }
  try {
    const now = performance.now();
    for (const r of await get('/robots')) store.updateRobot(robotView(r), now);
    tasks.renderRobots();
  } catch {
    // Reported by the connection banner.
  }
}

// The map label follows every map the store gets: from REST here, and from the snapshot the
// server sends again on the telemetry socket when a new map is put in use.
store.on('map', () => {
  const m = store.map;
  if (!m) return;
  const text = `${m.name} · ${m.width}×${m.height} cells · ${(m.cellSizeM * 100).toFixed(1)} cm`;
  $('map-name').textContent = text;
  $('map-name').title = text;
  // The canvas keeps the map's proportions where its height is not set by the layout.
  $('map').style.setProperty('--map-aspect', `${m.width} / ${m.height}`);
});

// ---- e-stop ----------------------------------------------------------------------------

function renderEstop(): void {
  $('estop-clear').hidden = !store.estop.active;
  $('estop').classList.toggle('engaged', store.estop.active);
  renderAlerts();
}
store.on('estop', renderEstop);

/** Formation ids of an `EstopStatus` reply, as the store keys them. */
function notePaused(ids: number[]): void {
  for (const id of ids) store.estopPaused.add(String(id));
}

// ---- operator banner -------------------------------------------------------------------

let alertsKey = '';
/** The banner below the header: everything that needs a person, one short line each. */
function renderAlerts(): void {
  const list = alerts(store);
  const paused = estopPausedFormations(store);
  const key = JSON.stringify([list, paused]);
  if (key === alertsKey) return;
  alertsKey = key;
  const estopLine = $('estop-banner');
  estopLine.hidden = !store.estop.active;
  const estopAlert = list.find((a) => a.kind === 'estop');
  if (estopAlert) estopLine.textContent = estopAlert.text;
  const items = list
    .filter((a) => a.kind !== 'estop')
    .map((a) => {
      const li = document.createElement('li');
      li.className = `alert alert-${a.kind}`;
      li.dataset.kind = a.kind;
      li.textContent = a.text;
      return li;
    });
  $('alerts-list').replaceChildren(estopLine, ...items);
  $('resume-all').hidden = paused.length === 0;
  $('alerts').hidden = list.length === 0;
  $('alerts').classList.toggle('estop-banner', store.estop.active);
}
window.setInterval(renderAlerts, 300);
store.on('tasks', renderAlerts);
store.on('formations', renderAlerts);

$('resume-all').onclick = async () => {
  const b = $<HTMLButtonElement>('resume-all');
  b.disabled = true;
  try {
    const reply = await post('/resume-all');
    for (const f of reply.formations) store.estopPaused.delete(String(f.id));
    const n = reply.formations.length;
    toast(n ? `Resumed ${n === 1 ? 'formation' : 'formations'} ${reply.formations.map((f) => f.id).join(', ')}` : 'Nothing was waiting to resume', 'ok');
  } catch (e) {
    toast(`Could not resume: ${e instanceof Error ? e.message : String(e)}`, 'error');
  } finally {
    b.disabled = false;
  }
  await tasks.refresh();
  renderAlerts();
};
$('estop').onclick = async () => {
  store.setEstop(true); // shown at once; the server's reply confirms
  store.estopHoldUntil = Infinity; // until the reply, older frames must not un-show it
  try {
    const reply = await post('/estop');
    // Frames serialized before the server acted may still arrive for a moment.
    store.estopHoldUntil = performance.now() + 500;
    store.setEstop(reply.engaged);
    notePaused(reply.paused_formations);
    toast('E-stop sent: all robots stopping', 'ok');
  } catch (e) {
    store.estopHoldUntil = 0;
    toast(`E-STOP FAILED: ${e instanceof Error ? e.message : String(e)}`, 'error');
  }
};
$('estop-clear').onclick = async () => {
  try {
    const reply = await post('/estop/clear');
    store.setEstop(reply.engaged);
    notePaused(reply.paused_formations);
    toast(reply.paused_formations.length ? 'E-stop cleared: paused formations wait for Resume all' : 'E-stop cleared', 'ok');
  } catch (e) {
    toast(`Could not clear e-stop: ${e instanceof Error ? e.message : String(e)}`, 'error');
  }
};
window.addEventListener('keydown', (ev) => {
  // Space bar outside form fields = e-stop, as on most robot consoles.
  if (ev.code === 'Space' && !(ev.target instanceof HTMLInputElement || ev.target instanceof HTMLSelectElement || ev.target instanceof HTMLButtonElement)) {
    ev.preventDefault();
    $('estop').click();
  }
});

// A discrete event (started, completed, aborted…) changes formations: reload them soon.
let eventRefresh = 0;
store.on('events', () => {
  window.clearTimeout(eventRefresh);
  eventRefresh = window.setTimeout(() => void tasks.refresh(), 150);
});

// ---- camera: enlarge -------------------------------------------------------------------

function enlargeCamera(on: boolean): void {
  $('camera-card').classList.toggle('enlarged', on);
  $('camera-enlarge').textContent = on ? 'Close' : 'Enlarge';
}
$('camera-enlarge').onclick = () => enlargeCamera(!$('camera-card').classList.contains('enlarged'));
window.addEventListener('keydown', (ev) => {
  if (ev.key === 'Escape') enlargeCamera(false);
});

// ---- pages -----------------------------------------------------------------------------

const cameraObserver = new IntersectionObserver((entries) => {
  for (const e of entries) {
    if (e.isIntersecting && !document.hidden) camera.start();
    else camera.stop();
  }
});

function route(): void {
  const page = location.hash.startsWith('#/runs') ? 'runs' : 'live';
  $('page-live').hidden = page !== 'live';
  $('page-runs').hidden = page !== 'runs';
  for (const a of document.querySelectorAll('nav a')) a.classList.toggle('active', (a as HTMLElement).dataset.page === page);
  if (page === 'runs') {
    camera.stop();
    void runs.load();
  }
}
window.addEventListener('hashchange', route);
$('runs-reload').onclick = () => void runs.load();

// ---- start -----------------------------------------------------------------------------

const params = new URLSearchParams(location.search);
const benchRobots = Number(params.get('bench') ?? 0);
if (benchRobots > 0) {
  startBench(store, renderer, benchRobots);
} else {
  const telemetry = new ReconnectingSocket({
    url: () => wsUrl('/telemetry'),
    staleMs: 4000,
    onMessage: (d) => {
      if (typeof d !== 'string') return;
      const now = performance.now();
      if (handleTelemetry(store, d, now)) {
        renderer.noteArrival(now);
        lastFrameAt = now;
      }
    },
    onState: onSocketState,
  });
  window.addEventListener('online', () => telemetry.reconnectNow());
  // A WebSocket refused for its token cannot tell the page why: after a sign-in both retry
  // at once, with the new token.
  onSignIn(() => {
    telemetry.reconnectNow();
    camera.retryNow();
  });
  cameraObserver.observe($('camera'));
  document.addEventListener('visibilitychange', () => {
    if (document.hidden) camera.stop();
  });
  window.setInterval(() => void pollRobots(), 1000);
  window.setInterval(() => void tasks.refresh(), 1000);
}
renderer.start();
plots.start();
window.setInterval(() => table.render(), 300);
table.render();
route();

/** Hooks for the browser tests and the render benchmark. */
declare global {
  interface Window {
    convoy: {
      store: typeof store;
      renderStats: () => typeof renderer.stats;
      cameraFrames: () => number;
      clientOfCell: (x: number, y: number) => { x: number; y: number } | null;
      /** How each robot was drawn in the last map frame: `lost`, `offline` or `ok`. */
      robotMarks: () => Record<string, string>;
      /** The y-axis labels each live chart drew last, by chart title. */
      plotTicks: () => Record<string, string[]>;
      /** The station labels the map drew last, by station name. */
      stationLabels: () => Record<string, string>;
      /** The chart tick labeller, for the browser tests. */
      tickLabels: typeof tickLabels;
      /** The runs page's charts of the shown run. */
      runCharts: () => ReturnType<RunsPage['chartSummaries']>;
    };
  }
}
window.convoy = {
  store,
  renderStats: () => renderer.stats,
  cameraFrames: () => camera.framesShown,
  clientOfCell: (x, y) => renderer.clientOfCell({ x, y }),
  robotMarks: () => Object.fromEntries(renderer.marks),
  plotTicks: () => Object.fromEntries(plots.ticks),
  runCharts: () => runs.chartSummaries(),
  stationLabels: () => Object.fromEntries(renderer.stationLabels),
  tickLabels,
};
