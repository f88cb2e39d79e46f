// The dashboard's live state: latest robots, routes, formations, tasks, per-robot history
// (the last 60 s of signals for the plots, pose samples for interpolation and trails).
// Views subscribe to it; only telemetry and REST replies write it.

import type { EventView, FormationView, MapView, Pose, RobotView, RouteView, TaskView } from './model';

/** Seconds of signal history kept per robot (the plots' window). */
export const HISTORY_S = 60;
/** Seconds of trail drawn behind each robot. */
export const TRAIL_S = 6;

/** Events kept (faults are dropped last). */
export const MAX_EVENTS = 300;

/** Column-oriented signal history of one robot (uPlot's data layout). */
export class History {
  t: number[] = [];
  v: number[] = [];
  omega: number[] = [];
  ex: number[] = [];
  ey: number[] = [];
  etheta: number[] = [];
  wl: number[] = [];
  wr: number[] = [];

  push(tS: number, r: RobotView): void {
    const last = this.t[this.t.length - 1];
    if (last !== undefined && tS <= last) return;
    this.t.push(tS);
    this.v.push(r.v);
    this.omega.push(r.omega);
    this.ex.push(r.error.x);
    this.ey.push(r.error.y);
    this.etheta.push(r.error.theta);
    this.wl.push(r.wheels.left);
    this.wr.push(r.wheels.right);
    const first = this.t[0];
    if (first !== undefined && tS - first > HISTORY_S * 1.1) this.trim(tS - HISTORY_S);
  }

  private trim(fromS: number): void {
    let i = 0;
    while (i < this.t.length && (this.t[i] as number) < fromS) i++;
    for (const k of ['t', 'v', 'omega', 'ex', 'ey', 'etheta', 'wl', 'wr'] as const) this[k].splice(0, i);
  }
}

/** A timestamped pose (dashboard clock, ms). */
export interface PoseSample {
  t: number;
  pose: Pose;
}

/** Per-robot pose samples: interpolation buffer and trail. */
export class Track {
  samples: PoseSample[] = [];

  push(t: number, pose: Pose): void {
    const last = this.samples[this.samples.length - 1];
    if (last && last.pose.x === pose.x && last.pose.y === pose.y && last.pose.theta === pose.theta) {
      last.t = t; // stationary: keep one sample, refresh its time
      return;
    }
    this.samples.push({ t, pose });
    const cutoff = t - TRAIL_S * 1000;
    let i = 0;
    while (i < this.samples.length - 2 && (this.samples[i] as PoseSample).t < cutoff) i++;
    if (i > 0) this.samples.splice(0, i);
  }
}

/** E-stop state as last reported. */
export interface EstopState {
  active: boolean;
}

type Listener = () => void;

/** The single source of truth the views read. */
export class Store {
  map: MapView | null = null;
  mapVersion = 0;
  routes = new Map<string, RouteView>();
  routesVersion = 0;
  robots = new Map<string, RobotView>();
  /** When each robot's latest reading arrived (ms, performance clock). */
  seenAt = new Map<string, number>();
  history = new Map<string, History>();
  tracks = new Map<string, Track>();
  formations = new Map<string, FormationView>();
  tasks = new Map<string, TaskView>();
  events: EventView[] = [];
  estop: EstopState = { active: false };
  /** Until this time (ms, performance clock) telemetry saying "no e-stop" is ignored: the
   * operator just pressed it and frames made before the server acted are still arriving. */
  estopHoldUntil = 0;
  /** Route planned by the task form, shown before it starts. */
  preview: RouteView | null = null;
  /** Cells picked on the map by the task form. */
  pick: { start: { x: number; y: number } | null; goal: { x: number; y: number } | null } = {
    start: null,
    goal: null,
  };
  selectedRobot: string | null = null;
  /** Whether the operator chose the selected robot (else the page follows a moving one). */
  selectionPinned = false;
  /** Formations the e-stop paused (seen running → paused while it was engaged, or listed by
   * the server's e-stop reply); they wait for an operator's resume. */
  estopPaused = new Set<string>();
  /** Telemetry frames received (for the status bar). */
  frames = 0;
  /** Frames the server said this client skipped. */
  skipped = 0;
  private listeners = new Map<string, Set<Listener>>();
  private readonly t0 = performance.now();

  /** Seconds since the page loaded (x axis of the plots). */
  nowS(): number {
    return (performance.now() - this.t0) / 1000;
  }

  /** Calls `fn` on every `topic` change; returns the unsubscribe. */
  on(topic: string, fn: Listener): () => void {
    let set = this.listeners.get(topic);
    if (!set) this.listeners.set(topic, (set = new Set()));
    set.add(fn);
    return () => set?.delete(fn);
  }

  /** Notifies the listeners of `topic`. */
  emit(topic: string): void {
    for (const fn of this.listeners.get(topic) ?? []) fn();
  }

  setMap(m: MapView): void {
    this.map = m;
    this.mapVersion++;
    this.emit('map');
  }

  setRoutes(routes: RouteView[]): void {
    this.routes = new Map(routes.map((r) => [r.id, r]));
    this.routesVersion++;
    this.emit('routes');
  }

  upsertRoute(r: RouteView): void {
    this.routes.set(r.id, r);
    this.routesVersion++;
    this.emit('routes');
  }

  removeRoute(id: string): void {
    if (this.routes.delete(id)) {
      this.routesVersion++;
      this.emit('routes');
    }
  }

  /** Records one telemetry (or REST) reading of a robot. */
  updateRobot(r: RobotView, tMs = performance.now()): void {
    this.robots.set(r.id, r);
    this.seenAt.set(r.id, tMs);
    if (!this.selectedRobot) this.selectedRobot = r.id;
    let h = this.history.get(r.id);
    if (!h) this.history.set(r.id, (h = new History()));
    h.push((tMs - this.t0) / 1000, r);
    if (r.pose) {
      let tr = this.tracks.get(r.id);
      if (!tr) this.tracks.set(r.id, (tr = new Track()));
      tr.push(tMs, r.pose);
    }
  }

  setFormations(fs: FormationView[]): void {
    for (const f of fs) this.noteFormation(f);
    for (const id of this.estopPaused) if (!fs.some((f) => f.id === id)) this.estopPaused.delete(id);
    this.formations = new Map(fs.map((f) => [f.id, f]));
    this.emit('formations');
  }

  upsertFormation(f: FormationView): void {
    this.noteFormation(f);
    this.formations.set(f.id, f);
    this.emit('formations');
  }

  /** Remembers a formation the e-stop paused; forgets it once it runs or ends. */
  private noteFormation(f: FormationView): void {
    const was = this.formations.get(f.id)?.state;
    if (f.state === 'paused' && was === 'running' && this.estop.active) this.estopPaused.add(f.id);
    else if (f.state !== 'paused') this.estopPaused.delete(f.id);
  }

  setTasks(ts: TaskView[]): void {
    this.tasks = new Map(ts.map((t) => [t.id, t]));
    this.emit('tasks');
  }

  /** Adds an event (newest first), unless the store has it already (from the server's
   * log). Past the cap, the oldest routine event goes first, so a burst of
   * `waypoint_reached` never pushes a fault out. */
  pushEvent(e: EventView): void {
    if (this.events.some((x) => x.key === e.key)) return;
    this.events.unshift(e);
    this.trimEvents();
    this.emit('events');
  }

  /** Adds entries of the server's event log (any order) to the events, skipping those
   * already here (seen live or read before), keeping newest first. */
  mergeEvents(es: EventView[]): void {
    const known = new Set(this.events.map((e) => e.key));
    const fresh = es.filter((e) => !known.has(e.key) && (known.add(e.key), true));
    for (const e of es) if (e.logId !== null) this.lastLogId = Math.max(this.lastLogId ?? 0, e.logId);
    if (fresh.length === 0) return;
    this.events = [...this.events, ...fresh].sort((a, b) => b.at - a.at);
    this.trimEvents();
    this.emit('events');
  }

  /** The newest id of the server's event log read so far (null before the first read). */
  lastLogId: number | null = null;

  private trimEvents(): void {
    while (this.events.length > MAX_EVENTS) {
      let i = this.events.length - 1;
      while (i > 0 && (this.events[i] as EventView).problem) i--;
      this.events.splice(i > 0 ? i : this.events.length - 1, 1);
    }
  }

  /** E-stop state as telemetry reports it (respects the hold after a press). */
  reportEstop(active: boolean, now = performance.now()): void {
    if (!active && now < this.estopHoldUntil) return;
    this.setEstop(active);
  }

  setEstop(active: boolean): void {
    if (this.estop.active !== active) {
      this.estop = { active };
      this.emit('estop');
    }
  }

  setPreview(r: RouteView | null): void {
    this.preview = r;
    this.emit('preview');
  }

  /** The operator selects a robot (the plots stop following moving robots). */
  select(robot: string): void {
    this.selectedRobot = robot;
    this.selectionPinned = true;
    this.emit('select');
  }

  /** Selects `robot` on the page's own initiative (the operator's choice stays pinned). */
  follow(robot: string): void {
    if (this.selectionPinned || this.selectedRobot === robot) return;
    this.selectedRobot = robot;
    this.emit('select');
  }
}

/** The page's store. */
export const store = new Store();
