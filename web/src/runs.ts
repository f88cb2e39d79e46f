// The runs page: recorded formation runs, newest first, the runs of one task grouped under
// it, each saying how and why it ended; its summary with labels and units, the recorded
// signals plotted with uPlot, the server-drawn PNG plots (click to enlarge) and the CSV
// download. Why a run was aborted comes from the server's event log (`aborted` events carry
// the reason) and a failed task's failure.

import uPlot from 'uplot';
import { API, ApiError, authedFetch, get } from './api';
import { token } from './auth';
import { parseCsv, type Table } from './csv';
import type { RunView } from './model';
import { CHARTS, type ChartSpec, chartOptions } from './plots';
import { runView } from './wire';

/** CSV column names accepted for each plotted signal. */
const SIGNAL_COLUMNS: Record<string, string[]> = {
  v: ['v'],
  omega: ['omega', 'w'],
  vSafe: ['v_safe'],
  omegaSafe: ['omega_safe'],
  ex: ['e_x', 'ex'],
  ey: ['e_y', 'ey'],
  etheta: ['e_theta', 'etheta'],
  wl: ['omega_l', 'wl', 'wheel_left', 'w_l'],
  wr: ['omega_r', 'wr', 'wheel_right', 'w_r'],
};

/** The charts of a recorded run per robot: the controller's command with the command after
 * the safety stage dashed beside it, the errors, and the wheel speeds sent. */
export const RUN_CHARTS: ChartSpec<string>[] = [
  {
    title: 'Velocities (dashed: after the safety stage)',
    unit: 'm/s · rad/s',
    series: [
      { label: 'v [m/s]', key: 'v', colour: '#2f80ed' },
      { label: 'v after safety [m/s]', key: 'vSafe', colour: '#1b4f99', dash: [6, 4] },
      { label: 'ω [rad/s]', key: 'omega', colour: '#eb5757' },
      { label: 'ω after safety [rad/s]', key: 'omegaSafe', colour: '#9c2a2a', dash: [6, 4] },
    ],
  },
  // The errors as the live charts show them; the wheel speeds are those sent.
  CHARTS[1] as ChartSpec<string>,
  { ...(CHARTS[2] as ChartSpec<string>), title: 'Wheel speeds sent' },
];

/** Times on the run's own clock: seconds since its first sample (runs recorded before the
 * server wrote them so counted from the server's start). */
export function sinceStart(t: number[]): number[] {
  const t0 = t.find((v) => Number.isFinite(v)) ?? 0;
  return t.map((v) => v - t0);
}

/** Per-robot series extracted from a recording (long format with a robot column, or wide). */
export function seriesByRobot(t: Table): Map<string, Record<string, number[]>> {
  const out = new Map<string, Record<string, number[]>>();
  const idx = (names: string[], suffix = ''): number =>
    t.header.findIndex((h) => names.some((n) => h.toLowerCase() === (suffix ? `${n}_${suffix}` : n) || h.toLowerCase() === (suffix ? `${suffix}.${n}` : n)));
  const tCol = sinceStart(t.columns[idx(['t', 'time', 't_s'])] ?? []);
  const robotCol = idx(['robot', 'robot_id', 'id']);
  if (robotCol >= 0) {
    const robots = t.columns[robotCol] as number[];
    robots.forEach((rid, row) => {
      const key = String(rid);
      let rec = out.get(key);
      if (!rec) out.set(key, (rec = { t: [] }));
      (rec.t as number[]).push(tCol[row] ?? row);
      for (const [sig, names] of Object.entries(SIGNAL_COLUMNS)) {
        const c = idx(names);
        ((rec[sig] ??= []) as number[]).push(c >= 0 ? ((t.columns[c] as number[])[row] ?? NaN) : NaN);
      }
    });
    return out;
  }
  // Wide format: one column per robot and signal, `r1_e_x` (prefix) or `e_x_1` (suffix).
  t.header.forEach((h, j) => {
    const prefix = /^(r?\d+)[_.](.+)$/i.exec(h);
    const suffix = prefix ? null : /^(.+)_(r?\d+)$/i.exec(h);
    const robotLabel = prefix?.[1] ?? suffix?.[2];
    const sigName = (prefix?.[2] ?? suffix?.[1] ?? '').toLowerCase();
    if (!robotLabel) return;
    const sig = Object.entries(SIGNAL_COLUMNS).find(([, names]) => names.includes(sigName))?.[0];
    if (!sig) return;
    const robot = robotLabel.replace(/^r/i, '');
    let rec = out.get(robot);
    if (!rec) out.set(robot, (rec = { t: tCol }));
    rec[sig] = t.columns[j] as number[];
  });
  for (const rec of out.values()) {
    for (const sig of Object.keys(SIGNAL_COLUMNS)) rec[sig] ??= tCol.map(() => NaN);
  }
  return out;
}

/** Runs of one task (newest first), or a run that served no task. */
export interface RunGroup {
  taskId: string | null;
  runs: RunView[];
}

/** Runs newest first, those of one task together under it; groups ordered by their newest
 * run. */
export function groupRuns(runs: RunView[]): RunGroup[] {
  const newest = [...runs].sort((a, b) => b.startedMs - a.startedMs || Number(b.id) - Number(a.id));
  const groups: RunGroup[] = [];
  const byTask = new Map<string, RunGroup>();
  for (const r of newest) {
    if (r.taskId === null) {
      groups.push({ taskId: null, runs: [r] });
      continue;
    }
    let g = byTask.get(r.taskId);
    if (!g) {
      g = { taskId: r.taskId, runs: [] };
      byTask.set(r.taskId, g);
      groups.push(g);
    }
    g.runs.push(r);
  }
  return groups;
}

/** A run's state in words. */
export function stateLabel(state: string): string {
  switch (state) {
    case 'completed':
      return 'Completed';
    case 'aborted':
      return 'Aborted';
    case 'interrupted':
      return 'Interrupted';
    case 'recording':
      return 'Recording';
    default:
      return state;
  }
}

/** What is known about why runs ended: abort reasons by formation, failures by task. */
export interface EndCauses {
  aborts: Map<string, string>;
  failures: Map<string, string>;
}

/** Why a run ended, as a sentence. */
export function endReason(run: RunView, causes: EndCauses): string {
  switch (run.state) {
    case 'completed':
      return 'The leader reached the end of the route.';
    case 'aborted': {
      // Kept with the run since the server records it; older runs: from the event log.
      const why = run.summary.reason ?? causes.aborts.get(run.formationId) ?? (run.taskId !== null ? causes.failures.get(run.taskId) : undefined);
      if (!why) return 'Aborted (the reason is no longer in the event log).';
      const sentence = /^aborted\b/i.test(why) ? why.charAt(0).toUpperCase() + why.slice(1) : `Aborted: ${why}`;
      return /[.!]$/.test(sentence) ? sentence : `${sentence}.`;
    }
    case 'interrupted':
      return 'The server stopped during the run.';
    case 'recording':
      return 'Still running: recording.';
    default:
      return run.state;
  }
}

const dash = '—';
const when = (ms: number | null | undefined): string => (ms === null || ms === undefined ? dash : new Date(ms).toLocaleString());

/** The summary as labelled values with units. */
export function summaryRows(run: RunView, causes: EndCauses): [string, string][] {
  const s = run.summary;
  return [
    ['Outcome', stateLabel(run.state)],
    ['Why it ended', endReason(run, causes)],
    ['Task', run.taskId ?? 'none'],
    ['Formation', run.formationId],
    ['Robots (leader first)', s.robots.join(' → ')],
    ['Started', when(s.started_ms)],
    ['Finished', when(s.finished_ms)],
    ['Duration', `${s.duration_s.toFixed(1)} s`],
    ['Min. pair distance', s.min_pair_distance_m === null || s.min_pair_distance_m === undefined ? dash : `${s.min_pair_distance_m.toFixed(3)} m`],
    ['Samples', String(s.samples)],
    ['Dropped samples', String(s.dropped_samples)],
    ['Guard trips', String(s.safety?.guard_trips ?? 0)],
    ['Safety-filter interventions', String(s.safety?.filter_interventions ?? 0)],
    ['Map', s.map ?? dash],
  ];
}

/** The runs page. */
export class RunsPage {
  private charts: uPlot[] = [];
  private selected: string | null = null;
  private causes: EndCauses = { aborts: new Map(), failures: new Map() };

  /** The shown run's charts: title, series labels and the time span (for the browser
   * tests). */
  chartSummaries(): { title: string; labels: string[]; t0: number; t1: number }[] {
    return this.charts.map((c) => {
      const t = (c.data[0] ?? []) as number[];
      return {
        title: c.root.querySelector('.u-title')?.textContent ?? '',
        labels: c.series.slice(1).map((s) => String(s.label ?? '')),
        t0: t[0] ?? NaN,
        t1: t[t.length - 1] ?? NaN,
      };
    });
  }

  constructor(
    private readonly listRoot: HTMLElement,
    private readonly detail: HTMLElement,
  ) {}

  /** Loads the run list (and what says why runs ended). */
  async load(): Promise<void> {
    let runs: RunView[];
    try {
      const [list, aborted, tasks] = await Promise.all([
        get('/runs'),
        get('/events', { query: { kind: 'aborted', limit: 1000 } }).catch(() => []),
        get('/tasks').catch(() => []),
      ]);
      runs = list.map(runView);
      const aborts = new Map<string, string>();
      for (const e of aborted) if (e.event.kind === 'aborted') aborts.set(String(e.event.formation_id), e.event.reason);
      const failures = new Map<string, string>();
      for (const t of tasks) if (t.failure) failures.set(String(t.id), t.failure);
      this.causes = { aborts, failures };
    } catch (e) {
      this.listRoot.replaceChildren(this.empty(`Could not load runs: ${e instanceof ApiError ? e.message : String(e)}`));
      return;
    }
    if (runs.length === 0) {
      this.listRoot.replaceChildren(this.empty('No runs recorded yet. Start a task on the live page.'));
      return;
    }
    const groups = groupRuns(runs);
    this.listRoot.replaceChildren(
      ...groups.map((g) => {
        const box = document.createElement('div');
        box.className = 'run-group';
        box.dataset.task = g.taskId ?? '';
        if (g.taskId !== null) {
          const h = document.createElement('div');
          h.className = 'run-group-head';
          h.textContent = `Task ${g.taskId}${g.runs.length > 1 ? ` · ${g.runs.length} runs` : ''}`;
          box.appendChild(h);
        }
        box.append(...g.runs.map((r) => this.item(r, g.taskId !== null)));
        return box;
      }),
    );
    const newest = groups[0]?.runs[0];
    const first = runs.find((r) => r.id === this.selected) ?? newest;
    if (first) await this.show(first);
  }

  private item(r: RunView, inTask: boolean): HTMLButtonElement {
    const b = document.createElement('button');
    b.className = `run-item${inTask ? ' in-task' : ''}`;
    b.dataset.run = r.id;
    b.dataset.state = r.state;
    b.innerHTML = '<b></b><span class="muted"></span><span class="run-why small"></span>';
    (b.children[0] as HTMLElement).textContent = inTask ? `Run ${r.id} · formation ${r.formationId}` : `Run ${r.id} · formation ${r.formationId} · no task`;
    (b.children[1] as HTMLElement).textContent = [stateLabel(r.state), `${r.durationS.toFixed(1)} s`, r.startedAt].join(' · ');
    const why = b.children[2] as HTMLElement;
    why.textContent = endReason(r, this.causes);
    why.classList.toggle('bad', r.state === 'aborted' || r.state === 'interrupted');
    b.onclick = () => void this.show(r);
    return b;
  }

  private empty(text: string): HTMLElement {
    const d = document.createElement('div');
    d.className = 'empty';
    d.textContent = text;
    return d;
  }

  /** Shows a plot over the page (Esc, a click or Close returns). */
  private enlarge(src: string, alt: string): void {
    const overlay = document.createElement('div');
    overlay.className = 'plot-overlay';
    overlay.dataset.testid = 'plot-overlay';
    const img = document.createElement('img');
    img.src = src;
    img.alt = alt;
    const close = document.createElement('button');
    close.className = 'btn small';
    close.type = 'button';
    close.textContent = 'Close';
    overlay.append(close, img);
    const done = (): void => {
      overlay.remove();
      document.removeEventListener('keydown', onKey);
    };
    const onKey = (e: KeyboardEvent): void => {
      if (e.key === 'Escape') done();
    };
    overlay.onclick = done;
    document.addEventListener('keydown', onKey);
    document.body.appendChild(overlay);
  }

  private async show(run: RunView): Promise<void> {
    this.selected = run.id;
    for (const b of this.listRoot.querySelectorAll('.run-item')) b.classList.toggle('active', (b as HTMLElement).dataset.run === run.id);
    for (const c of this.charts) c.destroy();
    this.charts = [];
    const base = `${API}/runs/${encodeURIComponent(run.id)}`;
    const head = document.createElement('div');
    head.className = 'run-head';
    const title = document.createElement('h2');
    title.textContent = run.title;
    const csv = document.createElement('a');
    csv.className = 'btn';
    csv.href = `${base}/telemetry.csv`;
    csv.download = `convoy-run-${run.id}.csv`;
    csv.textContent = 'Download CSV';
    csv.dataset.testid = 'csv-download';
    head.append(title, csv);
    const summary = document.createElement('dl');
    summary.className = 'summary';
    summary.dataset.testid = 'run-summary';
    for (const [label, value] of summaryRows(run, this.causes)) {
      const item = document.createElement('div');
      const dt = document.createElement('dt');
      dt.textContent = label;
      const dd = document.createElement('dd');
      dd.textContent = value;
      if (label === 'Why it ended') item.className = 'wide';
      item.append(dt, dd);
      summary.append(item);
    }
    const extras: HTMLElement[] = [];
    const rms = run.summary.rms;
    if (rms.length > 0) {
      const table = document.createElement('table');
      table.className = 'robots rms';
      table.innerHTML = '<thead><tr><th>Robot</th><th>RMS e_x (m)</th><th>RMS e_y (m)</th><th>RMS e_θ (rad)</th></tr></thead>';
      const body = document.createElement('tbody');
      for (const r of rms) {
        const tr = document.createElement('tr');
        for (const text of [String(r.robot_id), r.e_x.toFixed(3), r.e_y.toFixed(3), r.e_theta.toFixed(3)]) {
          const td = document.createElement('td');
          td.textContent = text;
          tr.appendChild(td);
        }
        body.appendChild(tr);
      }
      table.appendChild(body);
      extras.push(table);
    }
    const faults = run.summary.faults;
    if (faults.length > 0) {
      const f = document.createElement('div');
      f.className = 'bad small';
      f.dataset.testid = 'run-faults';
      const ul = document.createElement('ul');
      for (const text of faults) {
        const li = document.createElement('li');
        li.textContent = text;
        ul.appendChild(li);
      }
      f.append(`Faults during the run (${faults.length}):`, ul);
      extras.push(f);
    }
    const pngNames = run.summary.plots;
    if (pngNames.length > 0) {
      const gallery = document.createElement('div');
      gallery.className = 'png-plots';
      gallery.dataset.testid = 'run-pngs';
      for (const name of pngNames) {
        const a = document.createElement('a');
        const file = name.endsWith('.png') ? name : `${name}.png`;
        a.href = `${base}/plots/${encodeURIComponent(file)}`;
        a.title = 'Click to enlarge';
        const img = document.createElement('img');
        if (token()) {
          // An <img> cannot send the Authorization header: fetch it with the token instead.
          void authedFetch(a.href)
            .then((r) => (r.ok ? r.blob() : Promise.reject(new Error(`HTTP ${r.status}`))))
            .then((b) => (img.src = URL.createObjectURL(b)))
            .catch(() => a.remove());
        } else {
          img.src = a.href;
        }
        img.alt = `${name} plot of run ${run.id}`;
        img.loading = 'lazy';
        img.onerror = () => a.remove();
        a.onclick = (e) => {
          e.preventDefault();
          this.enlarge(img.src, img.alt);
        };
        const caption = document.createElement('span');
        caption.className = 'muted small';
        caption.textContent = name;
        a.append(img, caption);
        gallery.appendChild(a);
      }
      extras.push(gallery);
    }
    const plots = document.createElement('div');
    plots.className = 'run-plots';
    plots.dataset.testid = 'run-charts';
    this.detail.replaceChildren(head, summary, ...extras, plots);
    try {
      const res = await authedFetch(`${base}/telemetry.csv`);
      if (!res.ok) throw new Error(`HTTP ${res.status}`);
      const table = parseCsv(await res.text());
      const robots = seriesByRobot(table);
      const width = Math.max(260, Math.floor((plots.clientWidth - 16) / RUN_CHARTS.length) - 8);
      for (const [robot, rec] of robots) {
        const h3 = document.createElement('h3');
        h3.textContent = `Robot ${robot}`;
        const row = document.createElement('div');
        row.className = 'chart-row';
        plots.append(h3, row);
        for (const spec of RUN_CHARTS) {
          const host = document.createElement('div');
          host.className = 'chart';
          row.appendChild(host);
          const data: uPlot.AlignedData = [rec.t ?? [], ...spec.series.map((s) => rec[s.key] ?? [])];
          this.charts.push(new uPlot(chartOptions(spec, width, 180, 'time since the start [s]'), data, host));
        }
      }
      if (robots.size === 0) plots.append(this.empty('The recording has no per-robot signals.'));
    } catch (e) {
      plots.append(this.empty(`Recording not available (${String(e)}).`));
    }
  }
}
