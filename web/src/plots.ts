// Live per-robot plots (uPlot): v and ω, the robot-frame errors e_x, e_y, e_θ (3.14), and the
// wheel speeds ω_l, ω_r, over the last 60 s, as the thesis's figures show them.

import uPlot from 'uplot';
import 'uplot/dist/uPlot.min.css';
import { HISTORY_S, type History, type Store } from './store';

interface ChartSpec {
  title: string;
  unit: string;
  series: { label: string; key: keyof History; colour: string }[];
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

/** Builds the uPlot options of one chart. */
export function chartOptions(spec: ChartSpec, width: number, height: number, xLabel = 't [s]'): uPlot.Options {
  return {
    width,
    height,
    title: spec.title,
    legend: { live: true },
    cursor: { drag: { x: false, y: false } },
    scales: { x: { time: false } },
    axes: [
      { label: xLabel, size: 36, labelSize: 16, stroke: '#6b7280', grid: { stroke: '#eef0f3' } },
      { size: 48, stroke: '#6b7280', grid: { stroke: '#eef0f3' } },
    ],
    series: [
      { label: 't' },
      ...spec.series.map((s) => ({ label: s.label, stroke: s.colour, width: 1.5, points: { show: false } })),
    ],
  };
}

/** The live plots panel for the selected robot. */
export class LivePlots {
  private charts: uPlot[] = [];
  private robot: string | null = null;
  private timer = 0;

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

  private width(): number {
    return Math.max(240, Math.floor((this.root.clientWidth - 24) / CHARTS.length) - 8);
  }

  private build(): void {
    for (const c of this.charts) c.destroy();
    this.root.replaceChildren();
    this.charts = CHARTS.map((spec) => {
      const host = document.createElement('div');
      host.className = 'chart';
      this.root.appendChild(host);
      const empty: uPlot.AlignedData = [[], ...spec.series.map(() => [])];
      return new uPlot(chartOptions(spec, this.width(), 190), empty, host);
    });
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
    const id = this.store.selectedRobot;
    if (this.charts.length === 0 || id !== this.robot) {
      this.robot = id;
      this.build();
      this.refreshTabs();
    }
    if (!id) return;
    const h = this.store.history.get(id);
    if (!h) return;
    const now = this.store.nowS();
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
