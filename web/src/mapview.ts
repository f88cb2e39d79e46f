// The live map: a canvas drawn with requestAnimationFrame. The grid, blocked cells and
// stations are drawn once into an offscreen layer (redrawn on resize or map change), the
// reserved routes into a second cached layer (redrawn when routes change); robots, trails,
// formation links, goals and the task form's picks are drawn every frame from poses
// interpolated between telemetry samples.

import { formationEnded, type Cell, type MapView, type Pose, type RouteView } from './model';
import { BAD_STATUS, NO_DATA_MS, type RobotStatus } from './status';

/** The tag drawn under a robot whose status the map marks. */
const STATUS_TAG: Partial<Record<RobotStatus, string>> = {
  observed: 'OBSERVED',
  offline: 'OFFLINE',
  lost: 'LOST',
  blocked: 'BLOCKED',
  yielding: 'YIELDING',
  parking: 'PARKING',
};
import type { PoseSample, Store } from './store';

/** Colour of route `i` (and of its formation's robots). */
export function routeColour(i: number): string {
  const palette = ['#2f80ed', '#eb5757', '#27ae60', '#f2994a', '#9b51e0', '#00a3a3', '#d6336c', '#7c8a16'];
  return palette[((i % palette.length) + palette.length) % palette.length] as string;
}

/** Robot body radius drawn, metres (the thesis robots are ~20 cm across). */
const ROBOT_RADIUS_M = 0.1;

/** Metres ↔ canvas pixels for a map fitted into a canvas. */
export class Viewport {
  constructor(
    readonly map: MapView,
    readonly widthPx: number,
    readonly heightPx: number,
    /** Zoom factor over the fitted view (1 = whole map visible). */
    readonly zoom = 1,
    /** Pan in canvas pixels, added to the centred placement. */
    readonly pan = { x: 0, y: 0 },
    readonly pad = 12,
  ) {}

  /** Pixels per metre. */
  get scale(): number {
    const wM = this.map.width * this.map.cellSizeM;
    const hM = this.map.height * this.map.cellSizeM;
    const fit = Math.min((this.widthPx - 2 * this.pad) / wM, (this.heightPx - 2 * this.pad) / hM);
    return Math.max(1e-6, fit * this.zoom);
  }

  /** Offset that centres the map, plus the pan. */
  private get offset(): { x: number; y: number } {
    const k = this.scale;
    return {
      x: (this.widthPx - this.map.width * this.map.cellSizeM * k) / 2 + this.pan.x,
      y: (this.heightPx - this.map.height * this.map.cellSizeM * k) / 2 + this.pan.y,
    };
  }

  /** Canvas pixel of a world point (y up in the world, down on the canvas). */
  canvasFromWorld(x: number, y: number): { x: number; y: number } {
    const k = this.scale;
    const o = this.offset;
    const hM = this.map.height * this.map.cellSizeM;
    return { x: o.x + (x - this.map.originM.x) * k, y: o.y + (hM - (y - this.map.originM.y)) * k };
  }

  /** Top-left canvas pixel of a cell and its side in pixels. */
  cellRect(c: Cell): { x: number; y: number; side: number } {
    const side = this.map.cellSizeM * this.scale;
    const o = this.offset;
    return { x: o.x + c.x * side, y: o.y + c.y * side, side };
  }

  /** Centre of a cell in canvas pixels. */
  cellCentre(c: Cell): { x: number; y: number } {
    const r = this.cellRect(c);
    return { x: r.x + r.side / 2, y: r.y + r.side / 2 };
  }

  /** The cell under a canvas pixel, or null outside the map. */
  cellAt(px: number, py: number): Cell | null {
    const side = this.map.cellSizeM * this.scale;
    const o = this.offset;
    const x = Math.floor((px - o.x) / side);
    const y = Math.floor((py - o.y) / side);
    return x >= 0 && y >= 0 && x < this.map.width && y < this.map.height ? { x, y } : null;
  }

  /** World point of a canvas pixel. */
  worldFromCanvas(px: number, py: number): { x: number; y: number } {
    const k = this.scale;
    const o = this.offset;
    const hM = this.map.height * this.map.cellSizeM;
    return { x: (px - o.x) / k + this.map.originM.x, y: hM - (py - o.y) / k + this.map.originM.y };
  }
}

/** Shortest signed angle from a to b. */
function angleDelta(a: number, b: number): number {
  let d = (b - a) % (2 * Math.PI);
  if (d > Math.PI) d -= 2 * Math.PI;
  if (d <= -Math.PI) d += 2 * Math.PI;
  return d;
}

/** The pose at time `t` from timestamped samples (linear, angle along the short way). */
export function interpolate(samples: PoseSample[], t: number): Pose | null {
  const n = samples.length;
  if (n === 0) return null;
  const last = samples[n - 1] as PoseSample;
  if (t >= last.t) return last.pose;
  const first = samples[0] as PoseSample;
  if (t <= first.t) return first.pose;
  let hi = n - 1;
  while (hi > 0 && (samples[hi - 1] as PoseSample).t > t) hi--;
  const a = samples[hi - 1] as PoseSample;
  const b = samples[hi] as PoseSample;
  const u = b.t > a.t ? (t - a.t) / (b.t - a.t) : 1;
  return {
    x: a.pose.x + (b.pose.x - a.pose.x) * u,
    y: a.pose.y + (b.pose.y - a.pose.y) * u,
    theta: a.pose.theta + angleDelta(a.pose.theta, b.pose.theta) * u,
  };
}

/** Render timing (ms spent drawing each frame, and frame-to-frame intervals). */
export interface RenderStats {
  frames: number;
  drawMs: number[];
  intervalMs: number[];
}

/** The live map canvas. */
export class MapRenderer {
  private readonly ctx: CanvasRenderingContext2D;
  private staticLayer: HTMLCanvasElement | null = null;
  private routeLayer: HTMLCanvasElement | null = null;
  private staticKey = '';
  private routeKey = '';
  private vp: Viewport | null = null;
  private dpr = 1;
  private raf = 0;
  private lastFrame = 0;
  /** Interpolation delay behind the newest sample, ms (≈ 1.5 telemetry periods). */
  private delayMs = 150;
  private lastArrival = 0;
  private periodEma = 100;
  readonly stats: RenderStats = { frames: 0, drawMs: [], intervalMs: [] };
  /** How each robot was drawn in the last frame (browser tests): its status where the map
   * marks it (`estopped`, `observed`, `offline`, `lost`, `blocked`, `yielding`, `parking`),
   * else `ok`. */
  readonly marks = new Map<string, RobotStatus | 'ok'>();
  /** The station labels drawn last, by station name (browser tests). */
  readonly stationLabels = new Map<string, string>();
  /** Called with the clicked cell and the robot under the pointer (if any). */
  onClick: ((cell: Cell | null, robot: string | null) => void) | null = null;
  /** Cursor hint shown while the task form picks cells. */
  pickHint: string | null = null;
  private hover: Cell | null = null;
  private zoom = 1;
  private pan = { x: 0, y: 0 };
  private drag: { x: number; y: number; panX: number; panY: number; moved: boolean } | null = null;
  private suppressClick = false;

  constructor(
    private readonly canvas: HTMLCanvasElement,
    private readonly store: Store,
  ) {
    const ctx = canvas.getContext('2d');
    if (!ctx) throw new Error('2D canvas not available');
    this.ctx = ctx;
    new ResizeObserver(() => this.resize()).observe(canvas);
    canvas.addEventListener('click', (ev) => this.click(ev));
    canvas.addEventListener('mousemove', (ev) => {
      const r = canvas.getBoundingClientRect();
      this.hover = this.vp?.cellAt(ev.clientX - r.left, ev.clientY - r.top) ?? null;
    });
    canvas.addEventListener('mouseleave', () => (this.hover = null));
    canvas.addEventListener('wheel', (ev) => this.wheel(ev), { passive: false });
    canvas.addEventListener('mousedown', (ev) => {
      this.drag = { x: ev.clientX, y: ev.clientY, panX: this.pan.x, panY: this.pan.y, moved: false };
    });
    window.addEventListener('mousemove', (ev) => {
      const d = this.drag;
      if (!d) return;
      const dx = ev.clientX - d.x;
      const dy = ev.clientY - d.y;
      if (!d.moved && Math.hypot(dx, dy) < 4) return;
      d.moved = true;
      this.setView(this.zoom, { x: d.panX + dx, y: d.panY + dy });
    });
    window.addEventListener('mouseup', () => {
      this.suppressClick = this.drag?.moved ?? false;
      this.drag = null;
    });
    canvas.addEventListener('dblclick', () => this.setView(1, { x: 0, y: 0 }));
    this.resize();
  }

  /** Viewport (client) coordinates of a cell's centre, or null before the map is drawn. */
  clientOfCell(c: Cell): { x: number; y: number } | null {
    if (!this.vp) return null;
    const r = this.canvas.getBoundingClientRect();
    const p = this.vp.cellCentre(c);
    return { x: r.left + p.x, y: r.top + p.y };
  }

  /** Tells the renderer a telemetry frame arrived (adapts the interpolation delay). */
  noteArrival(t: number): void {
    if (this.lastArrival > 0) {
      const dt = t - this.lastArrival;
      if (dt > 0 && dt < 2000) this.periodEma = this.periodEma * 0.9 + dt * 0.1;
      this.delayMs = Math.min(400, Math.max(40, this.periodEma * 1.5));
    }
    this.lastArrival = t;
  }

  /** Starts the animation loop. */
  start(): void {
    const loop = (t: number): void => {
      this.raf = requestAnimationFrame(loop);
      if (this.lastFrame > 0) this.pushStat(this.stats.intervalMs, t - this.lastFrame);
      this.lastFrame = t;
      const t0 = performance.now();
      this.draw(performance.now());
      this.pushStat(this.stats.drawMs, performance.now() - t0);
      this.stats.frames++;
    };
    this.raf = requestAnimationFrame(loop);
  }

  /** Stops the animation loop. */
  stop(): void {
    cancelAnimationFrame(this.raf);
    this.raf = 0;
    this.lastFrame = 0;
  }

  private pushStat(a: number[], v: number): void {
    a.push(v);
    if (a.length > 600) a.shift();
  }

  private resize(): void {
    const r = this.canvas.getBoundingClientRect();
    this.dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(r.width * this.dpr));
    const h = Math.max(1, Math.round(r.height * this.dpr));
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
    }
    this.staticKey = '';
    this.routeKey = '';
  }

  private setView(zoom: number, pan: { x: number; y: number }): void {
    this.zoom = zoom;
    this.pan = pan;
    this.staticKey = '';
  }

  /** Wheel: zoom about the pointer (1× … 24×). */
  private wheel(ev: WheelEvent): void {
    const vp = this.vp;
    if (!vp) return;
    ev.preventDefault();
    const r = this.canvas.getBoundingClientRect();
    const px = ev.clientX - r.left;
    const py = ev.clientY - r.top;
    const world = vp.worldFromCanvas(px, py);
    const zoom = Math.min(24, Math.max(1, this.zoom * Math.exp(-ev.deltaY * 0.0015)));
    if (zoom === 1) {
      this.setView(1, { x: 0, y: 0 });
      return;
    }
    // Keep the world point under the pointer where it is.
    const next = new Viewport(vp.map, vp.widthPx, vp.heightPx, zoom, { x: 0, y: 0 });
    const at = next.canvasFromWorld(world.x, world.y);
    this.setView(zoom, { x: px - at.x, y: py - at.y });
  }

  private click(ev: MouseEvent): void {
    if (this.suppressClick) {
      this.suppressClick = false;
      return;
    }
    const vp = this.vp;
    if (!vp || !this.onClick) return;
    const r = this.canvas.getBoundingClientRect();
    const px = ev.clientX - r.left;
    const py = ev.clientY - r.top;
    let robot: string | null = null;
    let best = Infinity;
    const now = performance.now();
    for (const [id, tr] of this.store.tracks) {
      const p = interpolate(tr.samples, now - this.delayMs);
      if (!p) continue;
      const c = vp.canvasFromWorld(p.x, p.y);
      const d = Math.hypot(c.x - px, c.y - py);
      if (d < Math.max(10, ROBOT_RADIUS_M * vp.scale * 1.3) && d < best) {
        best = d;
        robot = id;
      }
    }
    this.onClick(vp.cellAt(px, py), robot);
  }

  private layer(existing: HTMLCanvasElement | null): HTMLCanvasElement {
    const c = existing ?? document.createElement('canvas');
    c.width = this.canvas.width;
    c.height = this.canvas.height;
    return c;
  }

  private drawStatic(map: MapView, vp: Viewport): void {
    this.staticLayer = this.layer(this.staticLayer);
    const g = this.staticLayer.getContext('2d');
    if (!g) return;
    g.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    g.clearRect(0, 0, vp.widthPx, vp.heightPx);
    const side = map.cellSizeM * vp.scale;
    const o = vp.cellRect({ x: 0, y: 0 });
    g.fillStyle = '#fbfcfd';
    g.fillRect(o.x, o.y, side * map.width, side * map.height);
    g.fillStyle = '#3a4250';
    for (let y = 0; y < map.height; y++) {
      for (let x = 0; x < map.width; x++) {
        if (map.blocked[y * map.width + x]) g.fillRect(o.x + x * side, o.y + y * side, side + 0.5, side + 0.5);
      }
    }
    if (side >= 4) {
      g.strokeStyle = 'rgba(60,70,90,0.13)';
      g.lineWidth = 1;
      g.beginPath();
      for (let x = 0; x <= map.width; x++) {
        g.moveTo(Math.round(o.x + x * side) + 0.5, o.y);
        g.lineTo(Math.round(o.x + x * side) + 0.5, o.y + side * map.height);
      }
      for (let y = 0; y <= map.height; y++) {
        g.moveTo(o.x, Math.round(o.y + y * side) + 0.5);
        g.lineTo(o.x + side * map.width, Math.round(o.y + y * side) + 0.5);
      }
      g.stroke();
    }
    g.strokeStyle = '#9aa3b2';
    g.strokeRect(o.x - 0.5, o.y - 0.5, side * map.width + 1, side * map.height + 1);
    g.font = `600 ${Math.max(9, Math.min(13, side * 0.45))}px system-ui, sans-serif`;
    g.textAlign = 'center';
    g.textBaseline = 'middle';
    for (const s of map.stations) {
      const r = vp.cellRect(s.cell);
      g.fillStyle = 'rgba(242,153,74,0.22)';
      g.fillRect(r.x + 1, r.y + 1, r.side - 2, r.side - 2);
      g.strokeStyle = '#d9822b';
      g.lineWidth = 1.5;
      g.strokeRect(r.x + 1.5, r.y + 1.5, r.side - 3, r.side - 3);
    }
  }

  /** Station names, drawn over the robots on a light pill at the bottom of their cell so a
   * robot standing there never hides them. A name wider than its cell (small cells on a
   * phone) overflows it onto the neighbours rather than being cut to "p…", kept inside the
   * map; only a name over 120 px is shortened. */
  private drawStationLabels(g: CanvasRenderingContext2D, vp: Viewport, map: MapView): void {
    const side = map.cellSizeM * vp.scale;
    const size = Math.max(9, Math.min(12, side * 0.3));
    g.font = `600 ${size}px system-ui, sans-serif`;
    g.textAlign = 'center';
    g.textBaseline = 'middle';
    this.stationLabels.clear();
    const room = 120;
    for (const s of map.stations) {
      const r = vp.cellRect(s.cell);
      let text = s.name;
      while (text.length > 1 && g.measureText(text).width > room - 6) text = text.slice(0, -1);
      if (text !== s.name) text = `${text.slice(0, -1)}…`;
      this.stationLabels.set(s.name, text);
      const w = Math.min(room, g.measureText(text).width + 6);
      const mapRight = vp.cellRect({ x: map.width - 1, y: s.cell.y });
      const left = vp.cellRect({ x: 0, y: s.cell.y }).x;
      const right = mapRight.x + mapRight.side;
      const cx = Math.min(Math.max(r.x + r.side / 2, left + w / 2), right - w / 2);
      const cy = r.y + r.side - size * 0.75 - 2;
      g.fillStyle = 'rgba(255,255,255,0.85)';
      g.fillRect(cx - w / 2, cy - size * 0.65, w, size * 1.3);
      g.fillStyle = '#8a4b0f';
      g.fillText(text, cx, cy + 0.5);
    }
  }

  private drawRoutes(vp: Viewport): void {
    this.routeLayer = this.layer(this.routeLayer);
    const g = this.routeLayer.getContext('2d');
    if (!g) return;
    g.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    g.clearRect(0, 0, vp.widthPx, vp.heightPx);
    let i = 0;
    for (const r of this.store.routes.values()) this.drawRoute(g, vp, r, routeColour(i++), false);
  }

  private drawRoute(g: CanvasRenderingContext2D, vp: Viewport, r: RouteView, colour: string, preview: boolean): void {
    const side = vp.map.cellSizeM * vp.scale;
    g.globalAlpha = preview ? 0.16 : 0.2;
    g.fillStyle = colour;
    for (const c of r.cells) {
      const rect = vp.cellRect(c);
      g.fillRect(rect.x, rect.y, rect.side, rect.side);
    }
    g.globalAlpha = 1;
    if (r.waypoints.length > 0) {
      g.strokeStyle = colour;
      g.lineWidth = Math.max(1.5, side * 0.08);
      g.setLineDash(preview ? [6, 5] : []);
      g.beginPath();
      r.waypoints.forEach((w, k) => {
        const p = vp.canvasFromWorld(w.x, w.y);
        if (k === 0) g.moveTo(p.x, p.y);
        else g.lineTo(p.x, p.y);
      });
      g.stroke();
      g.setLineDash([]);
      g.fillStyle = '#fff';
      const rad = Math.max(2, side * 0.09);
      for (const w of r.waypoints) {
        const p = vp.canvasFromWorld(w.x, w.y);
        g.beginPath();
        g.arc(p.x, p.y, rad, 0, 2 * Math.PI);
        g.fill();
        g.stroke();
      }
    }
  }

  /** The colour each live formation (and its route) is drawn in, for the map's legend. */
  formationColours(): { id: string; colour: string }[] {
    return [...this.store.formations.values()]
      .filter((f) => !formationEnded(f.state))
      .map((f) => {
        const idx = this.routeIndex(f.routeId);
        return { id: f.id, colour: idx >= 0 ? routeColour(idx) : '#4b5563' };
      });
  }

  private routeIndex(id: string | null): number {
    if (id === null) return -1;
    let i = 0;
    for (const k of this.store.routes.keys()) {
      if (k === id) return i;
      i++;
    }
    return -1;
  }

  /** Draws one frame at time `now` (ms, performance clock). */
  draw(now: number): void {
    const map = this.store.map;
    const cssW = this.canvas.width / this.dpr;
    const cssH = this.canvas.height / this.dpr;
    const g = this.ctx;
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.clearRect(0, 0, this.canvas.width, this.canvas.height);
    if (!map) {
      this.vp = null;
      g.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
      g.fillStyle = '#7a8494';
      g.font = '14px system-ui, sans-serif';
      g.textAlign = 'center';
      g.fillText('Waiting for the map…', cssW / 2, cssH / 2);
      return;
    }
    const sKey = `${this.store.mapVersion}:${this.canvas.width}x${this.canvas.height}:${this.zoom}:${this.pan.x},${this.pan.y}`;
    if (sKey !== this.staticKey || !this.vp) {
      this.vp = new Viewport(map, cssW, cssH, this.zoom, this.pan);
      this.drawStatic(map, this.vp);
      this.staticKey = sKey;
      this.routeKey = '';
    }
    const vp = this.vp;
    const rKey = `${sKey}:${this.store.routesVersion}`;
    if (rKey !== this.routeKey) {
      this.drawRoutes(vp);
      this.routeKey = rKey;
    }
    if (this.staticLayer) g.drawImage(this.staticLayer, 0, 0);
    if (this.routeLayer) g.drawImage(this.routeLayer, 0, 0);
    g.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    const side = map.cellSizeM * vp.scale;

    if (this.store.preview) this.drawRoute(g, vp, this.store.preview, '#111827', true);
    this.drawPicks(g, vp, side);

    // Poses at render time.
    const tRender = now - this.delayMs;
    const poses = new Map<string, Pose>();
    for (const [id, tr] of this.store.tracks) {
      const p = interpolate(tr.samples, tRender);
      if (p) poses.set(id, p);
    }

    // Formations still under way (ended ones draw no links, goals or colours).
    const live = [...this.store.formations.values()].filter((f) => !formationEnded(f.state));
    // Robot colour: its formation's route colour, else neutral.
    const colourOf = new Map<string, string>();
    for (const f of live) {
      const idx = this.routeIndex(f.routeId);
      for (const m of f.members) colourOf.set(m, idx >= 0 ? routeColour(idx) : '#4b5563');
    }

    // Goals: the last waypoint of each formation's route.
    for (const f of live) {
      const r = this.store.routes.get(f.routeId);
      const goal = r?.waypoints[r.waypoints.length - 1] ?? null;
      if (!goal) continue;
      const p = vp.canvasFromWorld(goal.x, goal.y);
      this.drawFlag(g, p.x, p.y, Math.max(10, side * 0.6), colourOf.get(f.members[0] ?? '') ?? '#111827');
    }

    // Trails.
    g.lineCap = 'round';
    for (const [id, tr] of this.store.tracks) {
      const s = tr.samples;
      if (s.length < 2) continue;
      g.strokeStyle = colourOf.get(id) ?? '#6b7280';
      g.lineWidth = Math.max(1, side * 0.05);
      g.globalAlpha = 0.45;
      g.beginPath();
      let started = false;
      for (const smp of s) {
        if (smp.t > tRender) break;
        const p = vp.canvasFromWorld(smp.pose.x, smp.pose.y);
        if (!started) g.moveTo(p.x, p.y);
        else g.lineTo(p.x, p.y);
        started = true;
      }
      const cur = poses.get(id);
      if (cur && started) {
        const p = vp.canvasFromWorld(cur.x, cur.y);
        g.lineTo(p.x, p.y);
      }
      g.stroke();
    }
    g.globalAlpha = 1;

    // Formation links (arrow per direction).
    for (const f of live) {
      for (const [from, to] of f.links) {
        const a = poses.get(from);
        const b = poses.get(to);
        if (!a || !b) continue;
        const pa = vp.canvasFromWorld(a.x, a.y);
        const pb = vp.canvasFromWorld(b.x, b.y);
        // A white casing under a line in the formation's colour reads on cells and walls.
        const colour = colourOf.get(from) ?? '#111827';
        g.strokeStyle = 'rgba(255,255,255,0.9)';
        g.lineWidth = 5;
        g.beginPath();
        g.moveTo(pa.x, pa.y);
        g.lineTo(pb.x, pb.y);
        g.stroke();
        g.strokeStyle = colour;
        g.lineWidth = 2.5;
        g.setLineDash([6, 4]);
        g.beginPath();
        g.moveTo(pa.x, pa.y);
        g.lineTo(pb.x, pb.y);
        g.stroke();
        g.setLineDash([]);
        // Arrowhead at the receiver's end (information flows from `from` to `to`).
        const ang = Math.atan2(pb.y - pa.y, pb.x - pa.x);
        const rr = ROBOT_RADIUS_M * vp.scale + 3;
        const tip = { x: pb.x - Math.cos(ang) * rr, y: pb.y - Math.sin(ang) * rr };
        g.fillStyle = colour;
        g.beginPath();
        g.moveTo(tip.x, tip.y);
        g.lineTo(tip.x - Math.cos(ang - 0.45) * 9, tip.y - Math.sin(ang - 0.45) * 9);
        g.lineTo(tip.x - Math.cos(ang + 0.45) * 9, tip.y - Math.sin(ang + 0.45) * 9);
        g.closePath();
        g.fill();
      }
    }

    // Robots.
    const rad = Math.max(6, ROBOT_RADIUS_M * vp.scale);
    g.font = `700 ${Math.max(9, Math.min(12, rad * 0.9))}px system-ui, sans-serif`;
    g.textAlign = 'center';
    g.textBaseline = 'middle';
    this.marks.clear();
    for (const [id, p] of poses) {
      const r = this.store.robots.get(id);
      const c = vp.canvasFromWorld(p.x, p.y);
      const since = now - (this.store.seenAt.get(id) ?? 0);
      // The server's status: those that need a person get a red ring and a tag, the runner's
      // own moves an amber tag; driving, assigned and idle robots are drawn plain.
      const status = !r || since > NO_DATA_MS ? null : r.status;
      const trouble = status && BAD_STATUS.has(status) ? status : null;
      const moving = status === 'yielding' || status === 'parking' ? status : null;
      this.marks.set(id, trouble ?? moving ?? 'ok');
      const stale = !r || trouble === 'lost' || trouble === 'offline' || (r.poseAgeMs ?? 0) + since > 250 + this.delayMs * 2;
      const colour = trouble === 'offline' ? '#475569' : stale ? '#9ca3af' : (colourOf.get(id) ?? '#4b5563');
      if (this.store.selectedRobot === id) {
        g.strokeStyle = '#111827';
        g.lineWidth = 2;
        g.beginPath();
        g.arc(c.x, c.y, rad + 4, 0, 2 * Math.PI);
        g.stroke();
      }
      g.fillStyle = colour;
      g.beginPath();
      g.arc(c.x, c.y, rad, 0, 2 * Math.PI);
      g.fill();
      // Heading: a wedge from the centre to the rim (canvas y is down, so -theta).
      const hx = Math.cos(-p.theta);
      const hy = Math.sin(-p.theta);
      g.strokeStyle = '#fff';
      g.lineWidth = Math.max(2, rad * 0.22);
      g.beginPath();
      g.moveTo(c.x, c.y);
      g.lineTo(c.x + hx * rad * 1.45, c.y + hy * rad * 1.45);
      g.stroke();
      g.strokeStyle = colour;
      g.lineWidth = Math.max(1, rad * 0.12);
      g.beginPath();
      g.moveTo(c.x, c.y);
      g.lineTo(c.x + hx * rad * 1.45, c.y + hy * rad * 1.45);
      g.stroke();
      if (trouble) {
        // Lost: the last known pose, ringed in dashed red; offline: a slate body, red ring;
        // blocked or e-stopped: its own colour, red ring.
        g.strokeStyle = '#dc2626';
        g.lineWidth = 2;
        g.setLineDash(trouble === 'lost' ? [4, 3] : []);
        g.beginPath();
        g.arc(c.x, c.y, rad + 2, 0, 2 * Math.PI);
        g.stroke();
        g.setLineDash([]);
      }
      const label = r ? String(r.markerId) : id;
      g.fillStyle = '#111827';
      g.fillText(label, c.x, c.y - rad - 8);
      // The e-stop is drawn once, as the red frame round the map, not as a tag per robot.
      const tag = trouble && trouble !== 'estopped' ? STATUS_TAG[trouble] : moving ? STATUS_TAG[moving] : null;
      if (tag) {
        const w = g.measureText(tag).width + 8;
        const y = c.y + rad + 10;
        g.fillStyle = trouble ? '#dc2626' : '#b45309';
        g.fillRect(c.x - w / 2, y - 7, w, 14);
        g.fillStyle = '#fff';
        g.fillText(tag, c.x, y + 0.5);
      }
    }

    this.drawStationLabels(g, vp, map);

    if (this.pickHint && this.hover) {
      const rect = vp.cellRect(this.hover);
      g.strokeStyle = '#111827';
      g.lineWidth = 2;
      g.strokeRect(rect.x + 1, rect.y + 1, rect.side - 2, rect.side - 2);
    }
    if (this.store.estop.active) {
      g.strokeStyle = 'rgba(220,38,38,0.9)';
      g.lineWidth = 6;
      g.strokeRect(3, 3, cssW - 6, cssH - 6);
    }
  }

  private drawPicks(g: CanvasRenderingContext2D, vp: Viewport, side: number): void {
    const mark = (c: { x: number; y: number } | null, label: string, colour: string): void => {
      if (!c) return;
      const r = vp.cellRect(c);
      g.fillStyle = colour;
      g.globalAlpha = 0.85;
      g.fillRect(r.x + 2, r.y + 2, r.side - 4, r.side - 4);
      g.globalAlpha = 1;
      g.fillStyle = '#fff';
      g.font = `700 ${Math.max(9, side * 0.5)}px system-ui, sans-serif`;
      g.textAlign = 'center';
      g.textBaseline = 'middle';
      g.fillText(label, r.x + r.side / 2, r.y + r.side / 2 + 1);
    };
    mark(this.store.pick.start, 'S', '#059669');
    mark(this.store.pick.goal, 'G', '#dc2626');
  }

  private drawFlag(g: CanvasRenderingContext2D, x: number, y: number, size: number, colour: string): void {
    g.strokeStyle = '#111827';
    g.lineWidth = 1.5;
    g.beginPath();
    g.moveTo(x, y);
    g.lineTo(x, y - size);
    g.stroke();
    g.fillStyle = colour;
    g.beginPath();
    g.moveTo(x, y - size);
    g.lineTo(x + size * 0.7, y - size * 0.8);
    g.lineTo(x, y - size * 0.6);
    g.closePath();
    g.fill();
  }
}
