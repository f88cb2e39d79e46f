// The runs page: recorded formation runs with their summary, the recorded signals plotted
// with uPlot, the server-drawn PNG plots and the CSV download.

import uPlot from 'uplot';
import { API, ApiError, authedFetch, get } from './api';
import { token } from './auth';
import { parseCsv, type Table } from './csv';
import type { RunView } from './model';
import { CHARTS, chartOptions } from './plots';
import { runView } from './wire';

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
    let runs: RunView[];
    try {
      runs = (await get('/runs')).map(runView);
    } catch (e) {
      this.listRoot.replaceChildren(this.empty(`Could not load runs: ${e instanceof ApiError ? e.message : String(e)}`));
      return;
    }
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
        (b.children[1] as HTMLElement).textContent = [r.state, `${r.durationS.toFixed(2)} s`, r.startedAt].filter(Boolean).join(' · ');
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
      if (/_ms$/.test(k) && typeof v === 'number' && v > 1e11) {
        // Wall-clock milliseconds: show as a date.
        const dt = document.createElement('dt');
        dt.textContent = k.replace(/_ms$/, '').replace(/_/g, ' ');
        const dd = document.createElement('dd');
        dd.textContent = new Date(v).toLocaleString();
        summary.append(dt, dd);
        continue;
      }
      const dt = document.createElement('dt');
      dt.textContent = k.replace(/_/g, ' ');
      const dd = document.createElement('dd');
      dd.textContent = typeof v === 'number' ? (Number.isInteger(v) ? String(v) : v.toFixed(4)) : String(v);
      summary.append(dt, dd);
    }
    const extras: HTMLElement[] = [];
    const rms = run.summary.rms;
    if (rms.length > 0) {
      const table = document.createElement('table');
      table.className = 'robots rms';
      table.innerHTML = '<thead><tr><th>Robot</th><th>RMS e_x [m]</th><th>RMS e_y [m]</th><th>RMS e_θ [rad]</th></tr></thead>';
      const body = document.createElement('tbody');
      for (const r of rms) {
        const tr = document.createElement('tr');
        for (const text of [String(r.robot_id), r.e_x.toFixed(4), r.e_y.toFixed(4), r.e_theta.toFixed(4)]) {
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
      f.textContent = `Faults: ${faults.join('; ')}`;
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
        a.target = '_blank';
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
        a.appendChild(img);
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
