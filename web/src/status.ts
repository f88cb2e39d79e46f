// What needs an operator: the server's status of each robot (estopped, observed, offline, lost,
// blocked, yielding, parking, driving, assigned, idle, with its reason), "no data" when no
// reading reaches the page, and the operator banner's list of troubles (e-stop engaged,
// lost, offline and blocked robots, blocked tasks, formations the e-stop left paused), each
// as a short sentence in the operator's words that names the robots.

import { formationEnded, taskEnded, type RobotView, type ServerRobotStatus, type TaskView } from './model';
import type { Store } from './store';

/** A pose older than this is "lost": the server's default `control.pose_timeout_ms`, after
 * which it commands the robot zero wheel speeds (the map greys robots past it). */
export const POSE_LIMIT_MS = 250;
/** A reading older than this (no telemetry reaching the page) is shown as "no data". */
export const NO_DATA_MS = 2000;

/** One robot's status as the dashboard shows it: the server's, or "no data". */
export type RobotStatus = 'no data' | ServerRobotStatus;

/** Statuses that need an operator (drawn in red). */
export const BAD_STATUS = new Set<RobotStatus>(['offline', 'lost', 'estopped', 'blocked']);

/** The live (not ended) task a robot is assigned to, if any. */
export function liveTaskOf(store: Store, id: string): TaskView | undefined {
  return [...store.tasks.values()].find((t) => t.robots.includes(id) && !taskEnded(t.state));
}

/** Whether the server says the robot is lost (pose older than its limit, or never seen). */
export function poseLost(r: RobotView): boolean {
  return r.status === 'lost';
}

/** The robot's status at `now` (ms, performance clock): the server's latest, or "no data"
 * when no reading of it has arrived for {@link NO_DATA_MS}. */
export function robotStatus(store: Store, id: string, now = performance.now()): RobotStatus {
  const r = store.robots.get(id);
  if (!r || now - (store.seenAt.get(id) ?? -Infinity) > NO_DATA_MS) return 'no data';
  return r.status;
}

/** Why the robot has its status (the server's words), or `null`. */
export function statusReason(store: Store, id: string, now = performance.now()): string | null {
  if (robotStatus(store, id, now) === 'no data') return 'no reading for over 2 s';
  return store.robots.get(id)?.statusReason ?? null;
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
  const by = new Map<RobotStatus, string[]>();
  for (const id of store.robots.keys()) {
    const s = robotStatus(store, id, now);
    by.set(s, [...(by.get(s) ?? []), id]);
  }
  // The e-stop has its own fixed line in the banner (`#estop-banner`, with the robots it
  // holds); listed here too so the list is complete for other readers.
  if (store.estop.active) out.push({ kind: 'estop', text: estopText(by.get('estopped') ?? []) });
  const lost = by.get('lost') ?? [];
  const offline = by.get('offline') ?? [];
  if (lost.length) out.push({ kind: 'lost', text: `${sentence(robotList(lost))} lost: the camera does not see ${lost.length === 1 ? 'its marker' : 'their markers'}, so ${lost.length === 1 ? 'it is' : 'they are'} stopped.` });
  if (offline.length) out.push({ kind: 'offline', text: `${sentence(robotList(offline))} offline: no serial link.` });
  const blockedRobots = by.get('blocked') ?? [];
  const covered = new Set<string>();
  for (const t of store.tasks.values()) {
    if (t.state !== 'blocked') continue;
    t.robots.forEach((r) => covered.add(r));
    const whose = t.robots.length ? ` (${robotList(t.robots)})` : '';
    out.push({ kind: 'blocked', text: `Task ${t.id} blocked${whose}${t.reason ? `: ${clause(t.reason)}` : ''}.` });
  }
  for (const f of store.formations.values()) {
    const ownTask = [...store.tasks.values()].some((t) => t.formationId === f.id && !taskEnded(t.state));
    if (f.blocked && !formationEnded(f.state) && !ownTask) {
      f.members.forEach((r) => covered.add(r));
      out.push({ kind: 'blocked', text: `Formation ${f.id} blocked (${robotList(f.members)}): ${clause(f.blocked)}.` });
    }
  }
  // Blocked robots no task or formation line names yet (a member held by a lost one), one
  // line per reason.
  const reasons = new Map<string, string[]>();
  for (const id of blockedRobots.filter((r) => !covered.has(r))) {
    const why = store.robots.get(id)?.statusReason ?? '';
    reasons.set(why, [...(reasons.get(why) ?? []), id]);
  }
  for (const [why, ids] of reasons) out.push({ kind: 'blocked', text: `${sentence(robotList(ids))} blocked${why ? `: ${clause(why)}` : ''}.` });
  const paused = estopPausedFormations(store);
  if (paused.length) out.push({ kind: 'estop-paused', text: `${sentence(robotList(paused, 'formation'))} paused by the e-stop: press Resume all when it is safe.` });
  return out;
}

/** The e-stop line: what it does, naming the robots it holds. */
export function estopText(held: string[]): string {
  const who = held.length ? `${robotList(held)} ${held.length === 1 ? 'is' : 'are'}` : 'every robot is';
  return `Emergency stop active — ${who} held at zero wheel speed until you clear it.`;
}
