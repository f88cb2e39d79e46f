// Wire format → view model. The only file that reads the server's JSON field names, and it
// reads them through the types generated from api-spec/openapi.yaml (`src/generated/api.d.ts`):
// a field the server renames or drops fails `tsc` here instead of silently falling back to
// a default. Optional fields (those the spec does not require) get their documented meaning
// (`null` = not known, e.g. a robot the camera has not seen yet).

import type { components } from './generated/api';
import type { Cell, EventView, FormationView, MapView, RobotView, RouteView, RunView, Station, TaskView } from './model';

type Schemas = components['schemas'];
/** `GET /map`, the snapshot's map. */
export type WireMap = Schemas['MapView'];
/** `GET /routes`, `POST /routes`, the snapshot's routes. */
export type WireRoute = Schemas['RouteView'];
/** `GET /robots` and the snapshot's robots. */
export type WireRobot = Schemas['RobotView'];
/** One robot of a telemetry frame. */
export type WireRobotTelemetry = Schemas['RobotTelemetry'];
/** `GET /formations` and the snapshot's formations. */
export type WireFormation = Schemas['FormationView'];
/** One formation of a telemetry frame (progress only). */
export type WireFormationProgress = Schemas['FormationProgress'];
/** `GET /tasks`. */
export type WireTask = Schemas['TaskView'];
/** `GET /runs`. */
export type WireRun = Schemas['RunSummary'];
/** A discrete event of the telemetry stream. */
export type WireEvent = Schemas['Event'];
/** Every message of the telemetry WebSocket, tagged by `type`. */
export type WireMessage = Schemas['WsMessage'];

/** A cell from `[column, row]`. */
export function cell(v: number[]): Cell {
  return { x: v[0] ?? 0, y: v[1] ?? 0 };
}

/** A point in metres from `[x, y]`. */
export function point(v: number[]): { x: number; y: number } {
  return { x: v[0] ?? 0, y: v[1] ?? 0 };
}

/** The map: MovingAI-style rows (`.` free, anything else blocked) and its placement. */
export function mapView(m: WireMap): MapView {
  const blocked = new Uint8Array(m.width * m.height);
  m.rows.forEach((row, y) => {
    for (let x = 0; x < Math.min(m.width, row.length); x++) blocked[y * m.width + x] = row[x] === '.' ? 0 : 1;
  });
  const stations: Station[] = Object.entries(m.stations ?? {}).map(([name, c]) => ({ name, cell: cell(c) }));
  return {
    name: m.name,
    width: m.width,
    height: m.height,
    cellSizeM: m.cell_size_m,
    // Absent = the map's lower-left corner is the world origin.
    originM: m.origin_m ? point(m.origin_m) : { x: 0, y: 0 },
    blocked,
    stations,
  };
}

/** A reserved route. */
export function routeView(r: WireRoute): RouteView {
  return { id: String(r.id), cells: r.cells.map(cell), waypoints: r.waypoints_m.map(point), cost: r.cost };
}

/** A dry-run plan from `POST /routes/preview` (no route id: nothing is reserved). */
export function routePreview(r: Schemas['RoutePreview']): RouteView {
  return { id: 'preview', cells: r.cells.map(cell), waypoints: r.waypoints_m.map(point), cost: r.cost };
}

/** A robot from `GET /robots` or one robot of a telemetry frame (same fields where they overlap). */
export function robotView(r: WireRobot | WireRobotTelemetry): RobotView {
  return {
    id: String(r.id),
    markerId: r.marker_id,
    pose: r.pose ?? null,
    poseAgeMs: r.pose_age_ms ?? null,
    link: r.link,
    online: r.link === 'online',
    v: r.v,
    omega: r.omega,
    error: { x: r.error.x, y: r.error.y, theta: r.error.theta },
    wheels: { left: r.wheels.left, right: r.wheels.right },
    formationId: r.formation_id === undefined || r.formation_id === null ? null : String(r.formation_id),
    status: r.status,
    statusReason: r.status_reason ?? null,
  };
}

/** A formation from `GET /formations` or the snapshot. */
export function formationView(f: WireFormation): FormationView {
  return {
    id: String(f.id),
    routeId: String(f.route_id),
    members: f.members.map((m) => String(m.robot_id)),
    links: f.links.map((l) => [String(l[0]), String(l[1])] as [string, string]),
    state: f.state,
    progress: f.progress,
    blocked: f.blocked ?? null,
  };
}

/** `f` with the state and progress of a telemetry frame's entry for it. */
export function withProgress(f: FormationView, p: WireFormationProgress): FormationView {
  return { ...f, state: p.state, progress: p.progress };
}

/** A place of a task spec: a station's name or `(column, row)`. */
function place(p: Schemas['Place']): string {
  return typeof p === 'string' ? p : `(${p[0]}, ${p[1]})`;
}

/** A pause cause in the operator's words. */
const PAUSE_TEXT: Record<Schemas['PauseCause'], string> = {
  operator: 'an operator',
  estop: 'the e-stop',
  restart: 'a server restart',
  member_lost: 'a lost robot (unseen by the camera or offline)',
};

/** A task from `GET /tasks`. */
export function taskView(t: WireTask): TaskView {
  const paused = t.pause_cause ? `paused by ${PAUSE_TEXT[t.pause_cause]}` : null;
  const blocked = t.wait_reason?.kind === 'blocked' ? t.wait_reason.reason : null;
  return {
    id: String(t.id),
    state: t.state,
    formationId: t.formation_id === undefined || t.formation_id === null ? null : String(t.formation_id),
    routeIds: t.route_ids.map(String),
    robots: t.robots.map(String),
    progress: t.progress.fraction,
    reason: t.failure ?? blocked ?? t.wait_message ?? paused,
    pauseCause: t.pause_cause ?? null,
    from: place(t.spec.from),
    to: place(t.spec.to),
  };
}

/** A recorded run from `GET /runs`. */
export function runView(r: WireRun): RunView {
  const task = r.task_id === undefined || r.task_id === null ? '' : `task ${r.task_id}`;
  return {
    id: String(r.id),
    title: [`Run ${r.id}`, task, `robots ${r.robots.join(', ')}`].filter(Boolean).join(' · '),
    startedAt: new Date(r.started_ms).toLocaleTimeString(),
    startedMs: r.started_ms,
    durationS: r.duration_s,
    state: r.state,
    taskId: r.task_id === undefined || r.task_id === null ? null : String(r.task_id),
    formationId: String(r.formation_id),
    summary: r,
  };
}

/** The event's details as short phrases ("formation 3", "point 2/5", "12.40 s"). */
function eventText(e: Schemas['EventKind']): string[] {
  switch (e.kind) {
    case 'started':
    case 'paused':
    case 'resumed':
      return [`formation ${e.formation_id}`];
    case 'waypoint_reached':
      return [`formation ${e.formation_id}`, `point ${e.index + 1}/${e.count}`];
    case 'completed':
      return [`formation ${e.formation_id}`, `${e.duration_s.toFixed(2)} s`];
    case 'aborted':
      return [`formation ${e.formation_id}`, e.reason];
    case 'fault': {
      const bits = [e.code, e.message];
      if (e.formation_id !== undefined && e.formation_id !== null) bits.unshift(`formation ${e.formation_id}`);
      if (e.robot_id !== undefined && e.robot_id !== null) bits.unshift(`robot ${e.robot_id}`);
      return bits;
    }
    case 'recovered':
      return [`robot ${e.robot_id}`, e.code];
    case 'task_changed':
      return [`task ${e.task_id}`, e.state, ...(e.message ? [e.message] : [])];
    case 'estop_engaged':
    case 'estop_cleared':
      return [];
  }
}

/** A discrete event of the telemetry stream, stamped with the dashboard's clock `now` (ms). */
export function eventView(e: WireEvent, now: number): EventView {
  return eventOf(e.event, now, `${e.seq}@${e.t_s}`, null);
}

/** An entry of the server's event log (`GET /events`), on the dashboard's clock. */
export function loggedEventView(e: Schemas['LoggedEvent']): EventView {
  return eventOf(e.event, e.at_ms - performance.timeOrigin, `${e.seq}@${e.t_s}`, e.id);
}

function eventOf(k: Schemas['EventKind'], at: number, key: string, logId: number | null): EventView {
  const formation = 'formation_id' in k && k.formation_id !== undefined && k.formation_id !== null ? String(k.formation_id) : null;
  const problem =
    k.kind === 'fault' || k.kind === 'aborted' || k.kind === 'estop_engaged' || (k.kind === 'task_changed' && (k.state === 'failed' || k.state === 'blocked'));
  return {
    at,
    key,
    logId,
    kind: k.kind,
    text: eventText(k).join(' · '),
    formationId: formation,
    waypoint: k.kind === 'waypoint_reached' ? { index: k.index, count: k.count } : null,
    problem,
  };
}
