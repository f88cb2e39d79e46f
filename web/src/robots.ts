// The robot table: link state, the server's status (idle, driving, lost, offline, …) and
// why, pose age, pose, velocities and current task.

import type { Store } from './store';
import { BAD_STATUS, NO_DATA_MS, POSE_LIMIT_MS, liveTaskOf, robotStatus, statusReason } from './status';

const fmt = (v: number | null | undefined, digits = 2): string =>
  v === null || v === undefined || !Number.isFinite(v) ? '—' : v.toFixed(digits);

/** Renders the robot table into a `<tbody>`; clicking a row selects the robot. */
export class RobotTable {
  constructor(
    private readonly body: HTMLTableSectionElement,
    private readonly store: Store,
  ) {}

  /** Redraws the rows (called at a few Hz, not per telemetry frame). */
  render(): void {
    const ids = [...this.store.robots.keys()].sort((a, b) => a.localeCompare(b, undefined, { numeric: true }));
    if (ids.length === 0) {
      const tr = document.createElement('tr');
      const td = document.createElement('td');
      td.colSpan = 10;
      td.className = 'empty';
      td.textContent = 'No robots reported yet.';
      tr.appendChild(td);
      this.body.replaceChildren(tr);
      return;
    }
    const rows = ids.map((id) => {
      const r = this.store.robots.get(id);
      const tr = document.createElement('tr');
      if (!r) return tr;
      tr.dataset.robot = id;
      tr.dataset.testid = `robot-row-${id}`;
      tr.classList.toggle('selected', this.store.selectedRobot === id);
      tr.onclick = () => this.store.select(id);
      // Age as of now: the server's figure plus the time since the reading arrived, so a
      // silent connection shows robots going stale instead of frozen "fresh" values.
      const now = performance.now();
      const since = now - (this.store.seenAt.get(id) ?? 0);
      const age = r.poseAgeMs === null ? null : r.poseAgeMs + since;
      const noData = since > NO_DATA_MS;
      const stale = (age ?? Infinity) > POSE_LIMIT_MS;
      const status = robotStatus(this.store, id, now);
      tr.classList.toggle('no-data', noData);
      tr.dataset.status = status;
      const liveTask = liveTaskOf(this.store, id);
      const task = liveTask ? `task ${liveTask.id}` : r.formationId ? `formation ${r.formationId}` : '—';
      const cells: [string, string][] = [
        [id, 'id'],
        [String(r.markerId), ''],
        [noData ? 'no data' : r.link, noData ? 'muted' : `link link-${r.link}`],
        [status, noData ? 'muted status' : `${BAD_STATUS.has(status) ? 'bad ' : ''}status status-${status.replace(' ', '-')}`],
        [statusReason(this.store, id, now) ?? '—', BAD_STATUS.has(status) ? 'why bad' : 'why muted'],
        [age === null ? '—' : age < 10000 ? `${Math.round(age)} ms` : `${(age / 1000).toFixed(0)} s`, stale ? 'bad' : ''],
        [r.pose ? `${fmt(r.pose.x)}, ${fmt(r.pose.y)}, ${fmt(r.pose.theta)}` : '—', 'mono'],
        [fmt(r.v), 'mono'],
        [fmt(r.omega), 'mono'],
        [task, ''],
      ];
      for (const [text, cls] of cells) {
        const td = document.createElement('td');
        td.textContent = text;
        if (cls) td.className = cls;
        tr.appendChild(td);
      }
      return tr;
    });
    this.body.replaceChildren(...rows);
  }
}
