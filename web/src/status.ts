// What needs an operator: one status per robot (offline, lost, e-stopped, blocked, driving,
// …) derived from the store, and the operator banner's list of troubles (e-stop engaged,
// lost robots, offline links, blocked tasks, formations the e-stop left paused), each as a
// short sentence in the operator's words.

import { formationEnded, taskEnded, type FormationView, type RobotView, type TaskView } from './model';
import type { Store } from './store';

/** A pose older than this is "lost": the server's default `control.pose_timeout_ms`, after
 * which it commands the robot zero wheel speeds (the API does not report the limit). */
export const POSE_LIMIT_MS = 250;
/** A reading older than this (no telemetry reaching the page) is shown as "no data". */
export const NO_DATA_MS = 2000;

/** One robot's status as the dashboard shows it, worst first. */
export type RobotStatus = 'no data' | 'offline' | 'lost' | 'estopped' | 'blocked' | 'paused' | 'driving' | 'assigned' | 'idle';

/** Statuses that need an operator (drawn in red). */
export const BAD_STATUS = new Set<RobotStatus>(['offline', 'lost', 'estopped', 'blocked']);

/** The live (not ended) task a robot is assigned to, if any. */
export function liveTaskOf(store: Store, id: string): TaskView | undefined {
  return [...store.tasks.values()].find((t) => t.robots.includes(id) && !taskEnded(t.state));
}

/** The live formation a robot belongs to, if any. */
function liveFormationOf(store: Store, r: RobotView): FormationView | undefined {
  const f = r.formationId ? store.formations.get(r.formationId) : undefined;
  return f && !formationEnded(f.state) ? f : undefined;
}

/** Whether the robot's pose is older than the server's limit (or it was never seen). */
export function poseLost(r: RobotView): boolean {
  return r.poseAgeMs === null || r.poseAgeMs > POSE_LIMIT_MS;
}

/** The robot's status at `now` (ms, performance clock). */
export function robotStatus(store: Store, id: string, now = performance.now()): RobotStatus {
  const r = store.robots.get(id);
  if (!r || now - (store.seenAt.get(id) ?? -Infinity) > NO_DATA_MS) return 'no data';
  if (!r.online) return 'offline';
  if (poseLost(r)) return 'lost';
  if (store.estop.active) return 'estopped';
  const task = liveTaskOf(store, id);
  const f = liveFormationOf(store, r);
  if (task?.state === 'blocked' || f?.blocked) return 'blocked';
  if (task?.state === 'paused' || f?.state === 'paused') return 'paused';
  if (f?.state === 'running') return 'driving';
  if (task || f) return 'assigned';
  return 'idle';
}

/** One line of the operator banner. */
export interface Alert {
  kind: 'estop' | 'lost' | 'offline' | 'blocked' | 'estop-paused';
  text: string;
}

/** "robot 2" / "robots 2 and 3" / "robots 1, 2 and 4". */
export function robotList(ids: string[], noun = 'robot'): string {
  const sorted = [...ids].sort((a, b) => a.localeCompare(b, undefined, { numeric: true }));
  if (sorted.length === 1) return `${noun} ${sorted[0]}`;
  return `${noun}s ${sorted.slice(0, -1).join(', ')} and ${sorted[sorted.length - 1]}`;
}

/** Formations the e-stop paused that still wait for an operator (the e-stop is clear). */
export function estopPausedFormations(store: Store): string[] {
  if (store.estop.active) return [];
  const ids = new Set<string>();
  for (const id of store.estopPaused) if (store.formations.get(id)?.state === 'paused') ids.add(id);
  for (const t of store.tasks.values()) {
    if (t.state === 'paused' && t.pauseCause === 'estop' && t.formationId && store.formations.get(t.formationId)?.state === 'paused') ids.add(t.formationId);
  }
  return [...ids].sort((a, b) => a.localeCompare(b, undefined, { numeric: true }));
}

/** `s` without a trailing full stop (reasons are embedded in sentences). */
const clause = (s: string): string => s.trim().replace(/\.$/, '');

/** `s` with its first letter in upper case (a sentence). */
const sentence = (s: string): string => s.charAt(0).toUpperCase() + s.slice(1);

/** Everything that needs a person now, worst first. */
export function alerts(store: Store, now = performance.now()): Alert[] {
  const out: Alert[] = [];
  // The e-stop has its own fixed line in the banner (`#estop-banner`); listed here too so the
  // list is complete for other readers.
  if (store.estop.active) out.push({ kind: 'estop', text: 'Emergency stop active — every robot is held at zero wheel speed until you clear it.' });
  const lost: string[] = [];
  const offline: string[] = [];
  for (const id of store.robots.keys()) {
    const s = robotStatus(store, id, now);
    if (s === 'lost') lost.push(id);
    if (s === 'offline') offline.push(id);
  }
  if (lost.length) out.push({ kind: 'lost', text: `${sentence(robotList(lost))} lost: the camera does not see ${lost.length === 1 ? 'its marker' : 'their markers'}, so ${lost.length === 1 ? 'it is' : 'they are'} stopped.` });
  if (offline.length) out.push({ kind: 'offline', text: `${sentence(robotList(offline))} offline: no serial link.` });
  for (const t of store.tasks.values()) {
    if (t.state === 'blocked') out.push({ kind: 'blocked', text: `Task ${t.id} blocked${t.reason ? `: ${clause(t.reason)}` : ''}.` });
  }
  for (const f of store.formations.values()) {
    const ownTask = [...store.tasks.values()].some((t) => t.formationId === f.id && !taskEnded(t.state));
    if (f.blocked && !formationEnded(f.state) && !ownTask) out.push({ kind: 'blocked', text: `Formation ${f.id} blocked: ${clause(f.blocked)}.` });
  }
  const paused = estopPausedFormations(store);
  if (paused.length) out.push({ kind: 'estop-paused', text: `${sentence(robotList(paused, 'formation'))} paused by the e-stop: press Resume all when it is safe.` });
  return out;
}
