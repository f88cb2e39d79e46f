// The runs page: past formation runs (issue 6) with their summary, the recorded signals
// plotted with uPlot, the server-drawn PNG plots and the CSV download. A server without
// the runs API (404) gets an explanatory empty state.

import uPlot from 'uplot';
import { API, ApiError, getOptional } from './api';
import { parseCsv, type Table } from './csv';
import type { RunView } from './model';
import { CHARTS, chartOptions } from './plots';
import { list, runView } from './wire';

/** CSV column names accepted for each plotted signal. */
const SIGNAL_COLUMNS: Record<string, string[]> = {
  v: ['v'],
  omega: ['omega', 'w'],
  ex: ['e_x', 'ex'],
  ey: ['e_y', 'ey'],
  etheta: ['e_theta', 'etheta'],
  wl: ['omega_l', 'wl', 'wheel_left', 'w_l'],
  wr: ['omega_r', 'wr', 'wheel_right', 'w_r'],
};

/** Per-robot series extracted from a recording (long format with a robot column, or wide). */
export function seriesByRobot(t: Table): Map<string, Record<string, number[]>> {
  const out = new Map<string, Record<string, number[]>>();
  const idx = (names: string[], suffix = ''): number =>
    t.header.findIndex((h) => names.some((n) => h.toLowerCase() === (suffix ? `${n}_${suffix}` : n) || h.toLowerCase() === (suffix ? `${suffix}.${n}` : n)));
  const tCol = t.columns[idx(['t', 'time', 't_s'])] ?? [];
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
  // Wide format: `v_1`, `e_x_2`, … (or `1.v`).
  const suffixes = new Set<string>();
  for (const h of t.header) {
    const m = /^(?:.*_)?(\w+?)$/.exec(h.split('.')[0] ?? '');
    const wide = /_(\w+)$/.exec(h);
    if (wide && /^\d+$|^r\d+$/.test(wide[1] ?? '')) suffixes.add(wide[1] as string);
    else if (m && h.includes('.')) suffixes.add(m[1] as string);
  }
  for (const s of suffixes) {
    const rec: Record<string, number[]> = { t: tCol };
    for (const [sig, names] of Object.entries(SIGNAL_COLUMNS)) {
      const c = idx(names, s);
      rec[sig] = c >= 0 ? (t.columns[c] as number[]) : tCol.map(() => NaN);
    }
    out.set(s, rec);
  }
  return out;
}

/** The runs page. */
export class RunsPage {
  private charts: uPlot[] = [];
  private selected: string | null = null;

  constructor(
    private readonly listRoot: HTMLElement,
    private readonly detail: HTMLElement,
  ) {}

  /** Loads the run list. */
  async load(): Promise<void> {
    let body: unknown | null;
    try {
      body = await getOptional('/runs');
    } catch (e) {
      this.listRoot.replaceChildren(this.empty(`Could not load runs: ${e instanceof ApiError ? e.message : String(e)}`));
      return;
    }
    if (body === null) {
      this.listRoot.replaceChildren(this.empty('This server does not record runs yet (no /api/v1/runs).'));
      this.detail.replaceChildren(this.empty('Runs appear here once the server records formation runs.'));
      return;
    }
    const runs = list(body, 'runs').map(runView).filter((r): r is RunView => r !== null);
    if (runs.length === 0) {
      this.listRoot.replaceChildren(this.empty('No runs recorded yet. Start a task on the live page.'));
      return;
    }
    this.listRoot.replaceChildren(
      ...runs.map((r) => {
        const b = document.createElement('button');
        b.className = 'run-item';
        b.dataset.run = r.id;
        b.innerHTML = '<b></b><span class="muted"></span>';
        (b.children[0] as HTMLElement).textContent = r.title;
        (b.children[1] as HTMLElement).textContent = [r.state, r.durationS !== null ? `${r.durationS.toFixed(2)} s` : '', r.startedAt ?? ''].filter(Boolean).join(' · ');
        b.onclick = () => void this.show(r);
        return b;
      }),
    );
    const first = runs.find((r) => r.id === this.selected) ?? runs[0];
    if (first) await this.show(first);
  }

  private empty(text: string): HTMLElement {
    const d = document.createElement('div');
    d.className = 'empty';
    d.textContent = text;
    return d;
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
    csv.download = `run-${run.id}.csv`;
    csv.textContent = 'Download CSV';
    csv.dataset.testid = 'csv-download';
    head.append(title, csv);
    const summary = document.createElement('dl');
    summary.className = 'summary';
    for (const [k, v] of Object.entries(run.summary)) {
      if (typeof v === 'object' && v !== null) continue;
      const dt = document.createElement('dt');
      dt.textContent = k.replace(/_/g, ' ');
      const dd = document.createElement('dd');
      dd.textContent = typeof v === 'number' ? (Number.isInteger(v) ? String(v) : v.toFixed(4)) : String(v);
      summary.append(dt, dd);
    }
    const plots = document.createElement('div');
    plots.className = 'run-plots';
    this.detail.replaceChildren(head, summary, plots);
    try {
      const res = await fetch(`${base}/telemetry.csv`);
      if (!res.ok) throw new Error(`HTTP ${res.status}`);
      const table = parseCsv(await res.text());
      const robots = seriesByRobot(table);
      const width = Math.max(260, Math.floor((plots.clientWidth - 16) / CHARTS.length) - 8);
      for (const [robot, rec] of robots) {
        const h3 = document.createElement('h3');
        h3.textContent = `Robot ${robot}`;
        const row = document.createElement('div');
        row.className = 'chart-row';
        plots.append(h3, row);
        for (const spec of CHARTS) {
          const host = document.createElement('div');
          host.className = 'chart';
          row.appendChild(host);
          const data: uPlot.AlignedData = [rec.t ?? [], ...spec.series.map((s) => rec[s.key] ?? [])];
          this.charts.push(new uPlot(chartOptions(spec, width, 180), data, host));
        }
      }
      if (robots.size === 0) plots.append(this.empty('The recording has no per-robot signals.'));
    } catch (e) {
      plots.append(this.empty(`Recording not available (${String(e)}).`));
    }
  }
}
