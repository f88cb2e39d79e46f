// The dashboard's view model: the shapes the UI draws. Wire messages (REST bodies and
// WebSocket frames) are turned into these by `wire.ts`, the only file that knows the server's
// field names.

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
  cost: number | null;
}

/** Link health of a robot's serial connection. */
export type LinkState = string;

/** One robot's latest state, as shown in the table, the map and the plots. */
export interface RobotView {
  id: string;
  /** The id as the server spells it (number or string), for request bodies. */
  rawId: string | number;
  markerId: number | null;
  pose: Pose | null;
  poseAgeMs: number | null;
  link: LinkState;
  online: boolean;
  v: number;
  omega: number;
  /** Robot-frame errors (3.14): e_x, e_y, e_θ. */
  error: { x: number; y: number; theta: number };
  /** Wheel speeds ω_l, ω_r in rad/s. */
  wheels: { left: number; right: number };
  formationId: string | null;
  taskId: string | null;
}

/** A formation: members (leader first), links and run state. */
export interface FormationView {
  id: string;
  routeId: string | null;
  members: string[];
  links: [string, string][];
  state: string;
  progress: number | null;
  goal: { x: number; y: number } | null;
}

/** A task (issue 6): a delivery with a formation. */
export interface TaskView {
  id: string;
  state: string;
  formationId: string | null;
  routeIds: string[];
  /** Assigned robots, leader first (empty until planned). */
  robots: string[];
  progress: number | null;
  reason: string | null;
  from: string;
  to: string;
}

/** A discrete event from the telemetry stream (started, waypoint reached, completed, fault). */
export interface EventView {
  at: number;
  kind: string;
  text: string;
}

/** One telemetry sample of one robot, timestamped with the dashboard's clock (ms). */
export interface Sample {
  t: number;
  robot: RobotView;
}

/** A past run (issue 6): its summary fields as key/value pairs. */
export interface RunView {
  id: string;
  title: string;
  startedAt: string | null;
  durationS: number | null;
  state: string;
  summary: Record<string, unknown>;
}
