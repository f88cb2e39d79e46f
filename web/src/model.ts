// The dashboard's view model: the shapes the UI draws. Wire messages (REST bodies and
// WebSocket frames) are turned into these by `wire.ts`, the only file that knows the server's
// field names. The enums (link, formation and task states) are the spec's own types, so a
// state the server adds or renames fails `tsc` wherever the UI switches on it.

import type { components } from './generated/api';

type Schemas = components['schemas'];

/** A pose in the world frame: metres, origin at the map's lower-left corner, y up. */
export interface Pose {
  x: number;
  y: number;
  theta: number;
}

/** A grid cell, MovingAI style: x = column, y = row, row 0 at the top. */
export interface Cell {
  x: number;
  y: number;
}

/** A named station (pickup / drop-off point) on the map. */
export interface Station {
  name: string;
  cell: Cell;
}

/** The warehouse map as the dashboard draws it. */
export interface MapView {
  name: string;
  width: number;
  height: number;
  cellSizeM: number;
  originM: { x: number; y: number };
  /** Row-major, `blocked[y * width + x]`, 1 = blocked. */
  blocked: Uint8Array;
  stations: Station[];
}

/** A reserved route: its cells and the corner-trimmed waypoints the leader tracks. */
export interface RouteView {
  id: string;
  cells: Cell[];
  waypoints: { x: number; y: number }[];
  cost: number;
}

/** Link health of a robot's serial connection. */
export type LinkState = Schemas['LinkStateView'];
/** A robot's status as the server states it (`estopped` > `observed` > `offline` > `lost` > `blocked` >
 * `yielding` / `parking` > `driving` > `assigned` > `idle`: the first that holds). */
export type ServerRobotStatus = Schemas['RobotStatus'];
/** Life cycle of a formation. */
export type FormationState = Schemas['FormationState'];
/** Life cycle of a task. */
export type TaskState = Schemas['TaskState'];

/** Whether a formation in state `s` has ended (its robots are free again). */
export const formationEnded = (s: FormationState): boolean => s === 'completed' || s === 'aborted';

/** Whether a task in state `s` has ended. */
export const taskEnded = (s: TaskState): boolean => s === 'completed' || s === 'failed' || s === 'aborted';

/** One robot's latest state, as shown in the table, the map and the plots. */
export interface RobotView {
  id: string;
  markerId: number;
  pose: Pose | null;
  poseAgeMs: number | null;
  link: LinkState;
  /** The serial link is up (`link === 'online'`). */
  online: boolean;
  v: number;
  omega: number;
  /** Robot-frame errors (3.14): e_x, e_y, e_θ. */
  error: { x: number; y: number; theta: number };
  /** Wheel speeds ω_l, ω_r in rad/s. */
  wheels: { left: number; right: number };
  formationId: string | null;
  /** The server's status of the robot. */
  status: ServerRobotStatus;
  /** Why it has that status, in the operator's words (`null` for idle). */
  statusReason: string | null;
}

/** A formation: members (leader first), links and run state. */
export interface FormationView {
  id: string;
  routeId: string;
  members: string[];
  links: [string, string][];
  state: FormationState;
  /** Fraction of route points reached, 0..1. */
  progress: number;
  /** Why it makes no progress (progress watchdog or collision guard), as a sentence. */
  blocked: string | null;
}

/** Why a running task was paused. */
export type PauseCause = Schemas['PauseCause'];

/** A delivery task driven by a formation. */
export interface TaskView {
  id: string;
  state: TaskState;
  formationId: string | null;
  routeIds: string[];
  /** Assigned robots, leader first (empty until planned). */
  robots: string[];
  /** Overall fraction done, 0..1. */
  progress: number;
  /** Why it fails, waits, is blocked or is paused, as a sentence. */
  reason: string | null;
  /** Why it is paused (state `paused`). */
  pauseCause: PauseCause | null;
  from: string;
  to: string;
}

/** A discrete event from the telemetry stream (started, waypoint reached, completed, fault). */
export interface EventView {
  /** When it happened (ms, performance clock; negative for events before the page loaded). */
  at: number;
  /** The same event seen on the WebSocket and in the server's log has the same key
   * (its server run's sequence number and time). */
  key: string;
  /** Its id in the server's event log, when it was read from there. */
  logId: number | null;
  kind: Schemas['EventKind']['kind'];
  text: string;
  /** The formation concerned, if any. */
  formationId: string | null;
  /** For `waypoint_reached`: the route point reached (0-based) and the route's count. */
  waypoint: { index: number; count: number } | null;
  /** Something an operator should see (faults, aborts, e-stop, tasks failed or blocked). */
  problem: boolean;
}

/** One telemetry sample of one robot, timestamped with the dashboard's clock (ms). */
export interface Sample {
  t: number;
  robot: RobotView;
}

/** A recorded run of a formation, with the server's summary. */
export interface RunView {
  id: string;
  title: string;
  startedAt: string;
  /** Start, ms since the Unix epoch (for newest-first order). */
  startedMs: number;
  durationS: number;
  state: string;
  /** The task the run served, if any. */
  taskId: string | null;
  formationId: string;
  summary: Schemas['RunSummary'];
}
