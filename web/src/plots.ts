// Live per-robot plots (uPlot): v and ω, the robot-frame errors e_x, e_y, e_θ (3.14), and the
// wheel speeds ω_l, ω_r, over the last 60 s, as the thesis's figures show them. Until the
// operator picks a robot the panel follows one that is moving; a chart with no samples in
// its window says so instead of drawing a placeholder axis.

import uPlot from 'uplot';
import 'uplot/dist/uPlot.min.css';
import { HISTORY_S, type History, type Store } from './store';

/** One chart: its title, unit and series, each read from a record by `key`. */
export interface ChartSpec<K extends string = keyof History> {
  title: string;
  unit: string;
  series: { label: string; key: K; colour: string; dash?: number[] }[];
}

/** The three charts drawn per robot. */
export const CHARTS: ChartSpec[] = [
  {
    title: 'Velocities',
    unit: 'm/s · rad/s',
    series: [
      { label: 'v [m/s]', key: 'v', colour: '#2f80ed' },
      { label: 'ω [rad/s]', key: 'omega', colour: '#eb5757' },
    ],
  },
  {
    title: 'Errors (robot frame)',
    unit: 'm · rad',
    series: [
      { label: 'e_x [m]', key: 'ex', colour: '#2f80ed' },
      { label: 'e_y [m]', key: 'ey', colour: '#27ae60' },
      { label: 'e_θ [rad]', key: 'etheta', colour: '#9b51e0' },
    ],
  },
  {
    title: 'Wheel speeds',
    unit: 'rad/s',
    series: [
      { label: 'ω_l [rad/s]', key: 'wl', colour: '#f2994a' },
      { label: 'ω_r [rad/s]', key: 'wr', colour: '#00a3a3' },
    ],
  },
];

/** The fewest decimals (at most 6) that write every multiple of `step` exactly: 0.25 → 2,
 * 2.5 → 1, 0.1 → 1, 5 → 0. */
export function stepDecimals(step: number): number {
  for (let d = 0; d < 6; d++) {
    const scaled = step * 10 ** d;
    if (Math.abs(scaled - Math.round(scaled)) < 1e-6 * Math.max(1, scaled)) return d;
  }
  return 6;
}

/** Tick labels for `splits` spaced `incr` apart: as many decimals as the spacing needs (a
 * 0.25 spacing reads 0.25, 0.50, not 0.3, 0.5), and never "-0" (a split a rounding error
 * below zero reads "0"). */
export function tickLabels(splits: number[], incr: number): string[] {
  const step = Number.isFinite(incr) && incr > 0 ? incr : 1;
  const decimals = stepDecimals(step);
  return splits.map((v) => {
    const text = v.toFixed(decimals);
    return /^-0(\.0*)?$/.test(text) ? text.slice(1) : text;
  });
}

/** The y range of a chart: the data's own (padded by uPlot), and for a flat signal (a robot
 * standing still reads 0) a small band around it instead of uPlot's 0–100 default. */
export function yRange(min: number | null, max: number | null): uPlot.Range.MinMax {
  if (min === null || max === null || !Number.isFinite(min) || !Number.isFinite(max)) return [-0.1, 0.1];
  if (max - min < 1e-9) {
    const d = Math.max(Math.abs(min) * 0.1, 0.1);
    return [min - d, max + d];
  }
  return uPlot.rangeNum(min, max, 0.1, true);
}

/** Speeds below these count as standing still (m/s, rad/s). */
const MOVING_V = 0.005;
const MOVING_OMEGA = 0.01;

/** Whether the history shows the robot moving in the last `seconds` up to `nowS`. */
export function movedWithin(h: History | undefined, nowS: number, seconds: number): boolean {
  if (!h) return false;
  for (let i = h.t.length - 1; i >= 0 && (h.t[i] as number) >= nowS - seconds; i--) {
    if (Math.abs(h.v[i] as number) > MOVING_V || Math.abs(h.omega[i] as number) > MOVING_OMEGA) return true;
  }
  return false;
}

/** Builds the uPlot options of one chart; `onTicks` sees the y-axis labels drawn. */
export function chartOptions(spec: ChartSpec<string>, width: number, height: number, xLabel = 't [s]', onTicks?: (labels: string[]) => void): uPlot.Options {
  return {
    width,
    height,
    title: spec.title,
    legend: { live: true },
    cursor: { drag: { x: false, y: false } },
    scales: { x: { time: false }, y: { range: (_u, min, max) => yRange(min, max) } },
    axes: [
      { label: xLabel, size: 36, labelSize: 16, stroke: '#6b7280', grid: { stroke: '#eef0f3' }, values: (_u, splits, _i, _s, incr) => tickLabels(splits, incr) },
      {
        size: 48,
        stroke: '#6b7280',
        grid: { stroke: '#eef0f3' },
        values: (_u, splits, _i, _s, incr) => {
          const labels = tickLabels(splits, incr);
          onTicks?.(labels);
          return labels;
        },
      },
    ],
    series: [
      { label: 't' },
      ...spec.series.map((s) => ({ label: s.label, stroke: s.colour, width: 1.5, points: { show: false }, ...(s.dash ? { dash: s.dash } : {}) })),
    ],
  };
}

/** The live plots panel for the selected robot. */
export class LivePlots {
  private charts: uPlot[] = [];
  private empties: HTMLElement[] = [];
  private robot: string | null = null;
  private timer = 0;
  /** The y-axis labels each chart drew last, by chart title (for the browser tests). */
  readonly ticks = new Map<string, string[]>();

  constructor(
    private readonly root: HTMLElement,
    private readonly tabs: HTMLElement,
    private readonly store: Store,
  ) {
    new ResizeObserver(() => this.resize()).observe(root);
    store.on('select', () => this.refreshTabs());
  }

  /** Starts periodic redraws (4 Hz is plenty for a 60 s window). */
  start(): void {
    this.timer = window.setInterval(() => this.update(), 250);
  }

  /** Chart width: three side by side, or fewer (down to one per row) on a narrow card. */
  private width(): number {
    const w = this.root.clientWidth;
    const perRow = Math.max(1, Math.min(CHARTS.length, Math.floor(w / 300)));
    return Math.max(200, Math.floor((w - 8 * (perRow - 1)) / perRow) - 2);
  }

  private build(): void {
    for (const c of this.charts) c.destroy();
    this.root.replaceChildren();
    this.empties = [];
    this.charts = CHARTS.map((spec) => {
      const host = document.createElement('div');
      host.className = 'chart';
      const note = document.createElement('div');
      note.className = 'chart-empty';
      note.dataset.testid = 'chart-empty';
      note.textContent = 'no samples yet';
      this.root.appendChild(host);
      const empty: uPlot.AlignedData = [[], ...spec.series.map(() => [])];
      const chart = new uPlot(
        chartOptions(spec, this.width(), 190, 't [s]', (labels) => this.ticks.set(spec.title, labels)),
        empty,
        host,
      );
      host.appendChild(note);
      this.empties.push(note);
      return chart;
    });
  }

  /** Until the operator picks a robot: keep a robot that moved in the last few seconds,
   * else switch to one that is moving now. */
  private followMoving(now: number): void {
    if (this.store.selectionPinned) return;
    const cur = this.store.selectedRobot;
    if (cur && movedWithin(this.store.history.get(cur), now, 3)) return;
    const ids = [...this.store.robots.keys()].sort((a, b) => a.localeCompare(b, undefined, { numeric: true }));
    const moving = ids.find((id) => movedWithin(this.store.history.get(id), now, 0.5));
    if (moving) this.store.follow(moving);
  }

  private resize(): void {
    const w = this.width();
    for (const c of this.charts) c.setSize({ width: w, height: 190 });
  }

  /** Redraws the robot selector tabs. */
  refreshTabs(): void {
    const ids = [...this.store.robots.keys()].sort((a, b) => a.localeCompare(b, undefined, { numeric: true }));
    const current = [...this.tabs.children].map((c) => (c as HTMLElement).dataset.robot).join(',');
    if (current !== ids.join(',')) {
      this.tabs.replaceChildren(
        ...ids.map((id) => {
          const b = document.createElement('button');
          b.className = 'tab';
          b.dataset.robot = id;
          b.textContent = `Robot ${id}`;
          b.onclick = () => this.store.select(id);
          return b;
        }),
      );
    }
    for (const b of this.tabs.children) {
      (b as HTMLElement).classList.toggle('active', (b as HTMLElement).dataset.robot === this.store.selectedRobot);
    }
  }

  /** Pushes the selected robot's history into the charts. */
  update(): void {
    if (this.tabs.children.length !== this.store.robots.size) this.refreshTabs();
    const now = this.store.nowS();
    this.followMoving(now);
    const id = this.store.selectedRobot;
    if (this.charts.length === 0 || id !== this.robot) {
      this.robot = id;
      this.build();
      this.refreshTabs();
    }
    const h = id ? this.store.history.get(id) : undefined;
    const last = h?.t[h.t.length - 1];
    const empty = !h || last === undefined || last < now - HISTORY_S;
    for (const note of this.empties) {
      note.hidden = !empty;
      note.textContent = !id ? 'No robot reported yet: no samples yet' : last === undefined ? `Robot ${id}: no samples yet` : `Robot ${id}: no samples in the last ${HISTORY_S} s`;
    }
    for (const c of this.charts) c.root.classList.toggle('is-empty', empty);
    if (!h || empty) return;
    CHARTS.forEach((spec, i) => {
      const chart = this.charts[i];
      if (!chart) return;
      const data: uPlot.AlignedData = [h.t, ...spec.series.map((s) => h[s.key] as number[])];
      chart.batch(() => {
        chart.setData(data);
        chart.setScale('x', { min: now - HISTORY_S, max: now });
      });
    });
  }

  /** Stops redraws. */
  stop(): void {
    window.clearInterval(this.timer);
  }
}
