// Wire format → view model. The only file that knows the server's JSON field names
// (api-spec/openapi.yaml and api-spec/asyncapi.yaml). Every reader tolerates missing or
// malformed fields: a bad frame degrades to defaults instead of breaking the page.

import type {
  Cell,
  EventView,
  FormationView,
  MapView,
  Pose,
  RobotView,
  RouteView,
  RunView,
  Station,
  TaskView,
} from './model';

type Json = Record<string, unknown>;

/** `v` as an object, or null. */
export function obj(v: unknown): Json | null {
  return v !== null && typeof v === 'object' && !Array.isArray(v) ? (v as Json) : null;
}

/** `v` as an array, or an empty one. */
export function arr(v: unknown): unknown[] {
  return Array.isArray(v) ? v : [];
}

/** The first of `keys` present in `o` as a finite number. */
export function num(o: Json | null, ...keys: string[]): number | null {
  if (!o) return null;
  for (const k of keys) {
    const v = o[k];
    if (typeof v === 'number' && Number.isFinite(v)) return v;
  }
  return null;
}

/** The first of `keys` present in `o` as a string (numbers are stringified: ids). */
export function str(o: Json | null, ...keys: string[]): string | null {
  if (!o) return null;
  for (const k of keys) {
    const v = o[k];
    if (typeof v === 'string') return v;
    if (typeof v === 'number' && Number.isFinite(v)) return String(v);
  }
  return null;
}

/** A cell from `[c, r]` or `{x, y}` / `{col, row}`. */
export function cell(v: unknown): Cell | null {
  if (Array.isArray(v) && v.length >= 2 && typeof v[0] === 'number' && typeof v[1] === 'number') {
    return { x: v[0], y: v[1] };
  }
  const o = obj(v);
  const x = num(o, 'x', 'col', 'c');
  const y = num(o, 'y', 'row', 'r');
  return x !== null && y !== null ? { x, y } : null;
}

/** A point in metres from `[x, y]` or `{x, y}`. */
export function point(v: unknown): { x: number; y: number } | null {
  if (Array.isArray(v) && v.length >= 2 && typeof v[0] === 'number' && typeof v[1] === 'number') {
    return { x: v[0], y: v[1] };
  }
  const o = obj(v);
  const x = num(o, 'x');
  const y = num(o, 'y');
  return x !== null && y !== null ? { x, y } : null;
}

/** A pose from `{x, y, theta}` or `[x, y, theta]`. */
export function pose(v: unknown): Pose | null {
  if (Array.isArray(v) && v.length >= 3 && v.every((e) => typeof e === 'number')) {
    return { x: v[0] as number, y: v[1] as number, theta: v[2] as number };
  }
  const o = obj(v);
  const x = num(o, 'x');
  const y = num(o, 'y');
  const theta = num(o, 'theta', 'heading', 'th');
  return x !== null && y !== null ? { x, y, theta: theta ?? 0 } : null;
}

/** The map from `GET /api/v1/map` (a serialized `Grid`, possibly wrapped in `{map: …}`). */
export function mapView(body: unknown): MapView | null {
  let o = obj(body);
  if (o && obj(o.map) && num(obj(o.map), 'width') !== null) o = obj(o.map);
  const width = num(o, 'width');
  const height = num(o, 'height');
  if (!o || width === null || height === null || width < 1 || height < 1) return null;
  const blocked = new Uint8Array(width * height);
  const raw = o.blocked;
  if (Array.isArray(raw)) {
    if (raw.length === width * height) {
      raw.forEach((b, i) => (blocked[i] = b === true || b === 1 ? 1 : 0));
    } else {
      // A list of blocked cells instead of a mask.
      for (const c of raw) {
        const k = cell(c);
        if (k && k.x >= 0 && k.y >= 0 && k.x < width && k.y < height) blocked[k.y * width + k.x] = 1;
      }
    }
  } else if (Array.isArray(o.rows)) {
    // MovingAI-style rows of characters: '.' free, anything else blocked.
    o.rows.forEach((row, y) => {
      if (typeof row !== 'string') return;
      for (let x = 0; x < Math.min(width, row.length); x++) {
        const ch = row[x];
        blocked[y * width + x] = ch === '.' || ch === 'G' || ch === 'S' ? 0 : 1;
      }
    });
  }
  const stations: Station[] = [];
  const rawStations = o.stations;
  if (Array.isArray(rawStations)) {
    for (const s of rawStations) {
      const so = obj(s);
      const name = str(so, 'name', 'id');
      const c = cell(so?.cell ?? so);
      if (name && c) stations.push({ name, cell: c });
    }
  } else if (obj(rawStations)) {
    for (const [name, c] of Object.entries(obj(rawStations) ?? {})) {
      const k = cell(c);
      if (k) stations.push({ name, cell: k });
    }
  }
  const origin = point(o.origin_m ?? o.origin) ?? { x: 0, y: 0 };
  return {
    name: str(o, 'name') ?? 'map',
    width,
    height,
    cellSizeM: num(o, 'cell_size_m', 'cell_size') ?? 0.353,
    originM: origin,
    blocked,
    stations,
  };
}

/** A route from `POST /routes` / `GET /routes/{id}`. */
export function routeView(body: unknown): RouteView | null {
  let o = obj(body);
  if (o && obj(o.route)) o = obj(o.route);
  const id = str(o, 'id', 'route_id');
  if (!o || id === null) return null;
  const cells = arr(o.cells ?? o.path).map(cell).filter((c): c is Cell => c !== null);
  const waypoints = arr(o.waypoints ?? o.waypoints_m ?? o.points)
    .map(point)
    .filter((p): p is { x: number; y: number } => p !== null);
  return { id, cells, waypoints, cost: num(o, 'cost') };
}

/** A list body: a bare array or `{items|routes|robots|…: [...]}`. */
export function list(body: unknown, ...keys: string[]): unknown[] {
  if (Array.isArray(body)) return body;
  const o = obj(body);
  for (const k of [...keys, 'items', 'data']) {
    if (o && Array.isArray(o[k])) return o[k] as unknown[];
  }
  return [];
}

function linkState(o: Json | null): string {
  const l = o?.link;
  if (typeof l === 'string') return l;
  const lo = obj(l);
  return str(lo, 'state', 'status') ?? str(o, 'link_state', 'state') ?? 'unknown';
}

/** A robot from `GET /robots` or one entry of a telemetry frame. */
export function robotView(body: unknown): RobotView | null {
  const o = obj(body);
  const id = str(o, 'id', 'robot_id', 'name');
  if (!o || id === null) return null;
  const errors = obj(o.error) ?? obj(o.errors) ?? obj(o.e) ?? o;
  const wheelsO = obj(o.wheels) ?? obj(o.wheel_speeds) ?? o;
  const wheelsA = Array.isArray(o.wheel_speeds) ? o.wheel_speeds : null;
  const link = linkState(o);
  const onlineField = o.online;
  const online =
    typeof onlineField === 'boolean'
      ? onlineField
      : !/offline|disconnected|down|lost/i.test(link);
  const p = pose(o.pose ?? (num(o, 'x') !== null ? o : null));
  const ageS = num(o, 'pose_age_s');
  const raw = o.id ?? o.robot_id ?? o.name;
  return {
    id,
    rawId: typeof raw === 'number' ? raw : id,
    markerId: num(o, 'marker_id', 'marker'),
    pose: p,
    poseAgeMs: num(o, 'pose_age_ms', 'age_ms') ?? (ageS !== null ? ageS * 1000 : null),
    link,
    online,
    v: num(o, 'v', 'linear') ?? 0,
    omega: num(o, 'omega', 'w', 'angular') ?? 0,
    error: {
      x: num(errors, 'x', 'e_x', 'ex') ?? 0,
      y: num(errors, 'y', 'e_y', 'ey') ?? 0,
      theta: num(errors, 'theta', 'e_theta', 'etheta') ?? 0,
    },
    wheels: {
      left:
        (wheelsA && typeof wheelsA[0] === 'number' ? wheelsA[0] : null) ??
        num(wheelsO, 'left', 'l', 'omega_l', 'wheel_left') ??
        0,
      right:
        (wheelsA && typeof wheelsA[1] === 'number' ? wheelsA[1] : null) ??
        num(wheelsO, 'right', 'r', 'omega_r', 'wheel_right') ??
        0,
    },
    formationId: str(o, 'formation', 'formation_id'),
    taskId: str(o, 'task', 'task_id'),
  };
}

/** A formation from `GET /formations` or a telemetry frame. */
export function formationView(body: unknown): FormationView | null {
  const o = obj(body);
  const id = str(o, 'id', 'formation_id');
  if (!o || id === null) return null;
  const members = arr(o.members)
    .map((m) => (typeof m === 'string' || typeof m === 'number' ? String(m) : str(obj(m), 'robot_id', 'id')))
    .filter((m): m is string => m !== null);
  let links: [string, string][] = arr(o.links)
    .map((l) => (Array.isArray(l) && l.length >= 2 ? ([String(l[0]), String(l[1])] as [string, string]) : null))
    .filter((l): l is [string, string] => l !== null);
  if (links.length === 0 && members.length > 1) {
    const bi = /bi/i.test(str(o, 'topology') ?? '');
    for (let i = 1; i < members.length; i++) {
      const a = members[i - 1] as string;
      const b = members[i] as string;
      links.push([a, b]);
      if (bi) links.push([b, a]);
    }
  }
  const prog = obj(o.progress);
  return {
    id,
    routeId: str(o, 'route_id', 'route'),
    members,
    links,
    state: str(o, 'state', 'status') ?? 'unknown',
    progress: num(o, 'progress') ?? num(prog, 'fraction', 'ratio') ?? null,
    goal: point(o.goal_m ?? o.goal),
  };
}

/** A readable sentence from a reason that is a string or a `{kind, ...fields}` object. */
export function describe(v: unknown): string | null {
  if (typeof v === 'string') return v.replace(/_/g, ' ');
  const o = obj(v);
  if (!o) return null;
  const kind = str(o, 'kind', 'type', 'cause');
  const rest = Object.entries(o)
    .filter(([k]) => k !== 'kind' && k !== 'type' && k !== 'cause')
    .map(([k, val]) => `${k.replace(/_/g, ' ')} ${Array.isArray(val) ? val.map((e) => (Array.isArray(e) ? `(${e.join(', ')})` : String(e))).join(', ') : String(val)}`);
  return [kind?.replace(/_/g, ' '), ...rest].filter(Boolean).join(' · ') || null;
}

/** A task from `GET /api/v1/tasks` (issue 6's `Task`: spec, state, progress, robots, …). */
export function taskView(body: unknown): TaskView | null {
  const o = obj(body);
  const id = str(o, 'id', 'task_id');
  if (!o || id === null) return null;
  const spec = obj(o.spec) ?? o;
  const place = (v: unknown): string => {
    if (typeof v === 'string') return v;
    const c = cell(v);
    return c ? `(${c.x}, ${c.y})` : '–';
  };
  const routeIds = arr(o.route_ids ?? o.routes)
    .map((r) => (typeof r === 'string' || typeof r === 'number' ? String(r) : str(obj(r), 'id')))
    .filter((r): r is string => r !== null);
  const single = str(o, 'route_id');
  if (single) routeIds.push(single);
  const progress = obj(o.progress);
  return {
    id,
    state: str(o, 'state', 'status') ?? 'unknown',
    formationId: str(o, 'formation_id', 'formation'),
    routeIds,
    robots: arr(o.robots).filter((r) => typeof r === 'number' || typeof r === 'string').map(String),
    progress: num(o, 'progress') ?? num(progress, 'fraction') ?? null,
    reason:
      describe(o.failure) ??
      describe(o.wait_reason) ??
      describe(o.pause_cause) ??
      str(o, 'reason', 'failure_reason'),
    from: place(spec.from),
    to: place(spec.to),
  };
}

/** A run summary from `GET /api/v1/runs`. */
export function runView(body: unknown): RunView | null {
  const o = obj(body);
  const id = str(o, 'id', 'run_id');
  if (!o || id === null) return null;
  const summary = obj(o.summary) ?? o;
  return {
    id,
    title:
      str(o, 'name', 'title', 'label') ??
      [`Run ${id}`, str(o, 'task_id') ? `task ${str(o, 'task_id')}` : '', Array.isArray(o.robots) ? `robots ${o.robots.join(', ')}` : '']
        .filter(Boolean)
        .join(' · '),
    startedAt:
      str(o, 'started_at', 'start', 'created_at') ??
      (num(o, 'started_ms') !== null ? new Date(num(o, 'started_ms') as number).toLocaleTimeString() : null),
    durationS: num(summary, 'completion_time_s', 'duration_s', 'time_s'),
    state: str(o, 'state', 'status', 'outcome') ?? '',
    summary,
  };
}

/** A discrete event from the telemetry stream, or null if `msg` is not one. */
export function eventView(msg: Json, now: number): EventView | null {
  const kind = str(msg, 'event', 'kind') ?? str(obj(msg.event), 'kind', 'type');
  if (!kind) return null;
  const detail = obj(msg.event) ?? msg;
  const bits: string[] = [];
  for (const k of ['formation_id', 'formation', 'robot_id', 'robot', 'task_id', 'code', 'message', 'reason']) {
    const v = detail[k];
    if (typeof v === 'string' || typeof v === 'number') bits.push(k === 'message' || k === 'reason' ? String(v) : `${k.replace(/_id$/, '')} ${v}`);
  }
  const index = num(detail, 'index');
  const count = num(detail, 'count');
  if (index !== null) bits.push(count !== null ? `point ${index + 1}/${count}` : `point ${index + 1}`);
  const dur = num(detail, 'duration_s');
  if (dur !== null) bits.push(`${dur.toFixed(2)} s`);
  return { at: now, kind, text: bits.join(' · ') };
}
