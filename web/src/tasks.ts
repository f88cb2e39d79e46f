// Task submission and run control: a task is one `POST /api/v1/tasks` (the server picks the
// robots, plans, queues and runs it); the route can be previewed on the map first (a dry-run
// `POST /routes/preview`, which reserves nothing). Number fields take their limits from the
// server's OpenAPI document and flag a value outside them before anything is sent.
// Formations and tasks get their controls (start, pause, resume, abort, cancel) by state.

import { ApiError, get, post } from './api';
import { outOfBounds, schemaBounds, type Bounds } from './limits';
import type { components } from './generated/api';
import { formationEnded, taskEnded, type Cell, type RobotView, type RouteView } from './model';
import { NO_DATA_MS, poseLost, robotList } from './status';
import type { Store } from './store';
import { formationView, routePreview, routeView, taskView } from './wire';

type TaskSpec = components['schemas']['TaskSpec'];
type Place = components['schemas']['Place'];
type Topology = components['schemas']['Topology'];

/** Which cell the next map click fills. */
export type PickMode = 'start' | 'goal' | null;

function h<K extends keyof HTMLElementTagNameMap>(
  tag: K,
  attrs: Record<string, string> = {},
  ...children: (Node | string)[]
): HTMLElementTagNameMap[K] {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') el.className = v;
    else el.setAttribute(k, v);
  }
  el.append(...children);
  return el;
}


const cellText = (c: Cell | null): string => (c ? `(${c.x}, ${c.y})` : '—');

/** The operations panel: task form, active formations/tasks with their controls. */
export class TaskPanel {
  pickMode: PickMode = null;
  /** Called when the pick mode changes (the map shows a hint). */
  onPickMode: ((m: PickMode) => void) | null = null;
  private readonly el: Record<string, HTMLElement> = {};
  /** Limits of the number fields, from the server's OpenAPI document (none until loaded). */
  private readonly limits: Record<'offset' | 'count', { bounds: Bounds | null; label: string; unit: string }> = {
    offset: { bounds: null, label: 'Offset', unit: 'm' },
    count: { bounds: null, label: 'Robot count', unit: '' },
  };

  constructor(
    private readonly root: HTMLElement,
    private readonly listRoot: HTMLElement,
    private readonly store: Store,
    private readonly toast: (msg: string, kind?: 'ok' | 'error') => void,
  ) {
    this.render();
    store.on('formations', () => this.renderList());
    store.on('tasks', () => this.renderList());
    store.on('map', () => this.renderStations());
  }

  private q<T extends HTMLElement>(name: string): T {
    return this.el[name] as T;
  }

  private render(): void {
    const field = (label: string, ...body: (Node | string)[]): HTMLElement =>
      h('div', { class: 'field' }, h('label', {}, label), h('div', { class: 'field-body' }, ...body));
    const fieldError = (name: string): HTMLElement => h('div', { class: 'field-error', 'data-testid': `${name}-error`, role: 'alert', hidden: '' });

    const fromStation = h('select', { 'data-testid': 'from-station', 'aria-label': 'from station' });
    const toStation = h('select', { 'data-testid': 'to-station', 'aria-label': 'to station' });
    const pickStart = h('button', { class: 'btn small', 'data-testid': 'pick-start', type: 'button' }, 'Pick on map');
    const pickGoal = h('button', { class: 'btn small', 'data-testid': 'pick-goal', type: 'button' }, 'Pick on map');
    const fromLeader = h('button', { class: 'btn small ghost', 'data-testid': 'from-leader', type: 'button', title: "Start at the leader's cell" }, 'Leader');
    const startText = h('span', { class: 'cell-text', 'data-testid': 'start-cell' }, '—');
    const goalText = h('span', { class: 'cell-text', 'data-testid': 'goal-cell' }, '—');
    const modeCount = h('input', { type: 'radio', name: 'robot-mode', value: 'count', checked: '' });
    const modePick = h('input', { type: 'radio', name: 'robot-mode', value: 'pick' });
    const count = h('input', { type: 'number', step: '1', value: '2', 'data-testid': 'robot-count', class: 'num', 'aria-label': 'robot count' });
    const robotBoxes = h('div', { class: 'robot-boxes', 'data-testid': 'robot-boxes' });
    const topology = h(
      'select',
      { 'data-testid': 'topology' },
      h('option', { value: 'unidirectional' }, 'Unidirectional (CU)'),
      h('option', { value: 'bidirectional' }, 'Bidirectional (CB)'),
    );
    const offset = h('input', { type: 'number', step: '0.05', value: '0.25', class: 'num', 'data-testid': 'offset', 'aria-label': 'offset between robots (m)' });
    const offsetError = fieldError('offset');
    const countError = fieldError('count');
    const ret = h('input', { type: 'checkbox', 'data-testid': 'return-trip' });
    const priority = h('input', { type: 'number', step: '1', value: '0', class: 'num', 'data-testid': 'priority', title: 'Larger starts first among queued tasks' });
    const preview = h('button', { class: 'btn', 'data-testid': 'preview', type: 'button' }, 'Preview route');
    const submit = h('button', { class: 'btn primary', 'data-testid': 'submit-task', type: 'button' }, 'Start task');
    const clear = h('button', { class: 'btn ghost', type: 'button', 'data-testid': 'clear-task' }, 'Clear');
    const info = h('div', { class: 'route-info', 'data-testid': 'route-info' });

    Object.assign(this.el, { fromStation, toStation, startText, goalText, count, robotBoxes, topology, offset, ret, priority, info, pickStart, pickGoal, modeCount, modePick, submit, offsetError, countError });
    offset.oninput = () => this.checkField('offset');
    count.oninput = () => this.checkField('count');
    modeCount.onchange = modePick.onchange = () => this.checkField('count');

    pickStart.onclick = () => this.setPickMode(this.pickMode === 'start' ? null : 'start');
    pickGoal.onclick = () => this.setPickMode(this.pickMode === 'goal' ? null : 'goal');
    fromLeader.onclick = () => this.startAtLeader();
    fromStation.onchange = () => this.pickStation('start', fromStation.value);
    toStation.onchange = () => this.pickStation('goal', toStation.value);
    preview.onclick = () => void this.preview();
    submit.onclick = () => void this.submit();
    clear.onclick = () => void this.clear();

    this.root.replaceChildren(
      h('h2', {}, 'New task'),
      field('From', h('div', { class: 'row' }, startText, pickStart, fromLeader), fromStation),
      field('To', h('div', { class: 'row' }, goalText, pickGoal), toStation),
      field(
        'Robots',
        h('div', { class: 'row' }, h('label', { class: 'inline' }, modeCount, ' Count '), count, h('label', { class: 'inline' }, modePick, ' Choose')),
        countError,
        robotBoxes,
      ),
      field('Topology', topology),
      field('Offset', h('div', { class: 'row' }, offset, h('span', { class: 'muted' }, 'm between robots')), offsetError),
      field('', h('label', { class: 'inline' }, ret, ' Return trip'), h('label', { class: 'inline' }, 'Priority ', priority)),
      info,
      h('div', { class: 'row actions' }, preview, submit, clear),
    );
    this.renderStations();
  }

  /** Takes the number fields' limits from the server's OpenAPI document: the task offset
   * (`TaskSpec.offset_m`) and the robot count (the number variant of `TaskSpec.robots`). */
  applyLimits(doc: unknown): void {
    this.limits.offset.bounds = schemaBounds(doc, 'TaskSpec', 'offset_m');
    this.limits.count.bounds = schemaBounds(doc, 'TaskSpec', 'robots');
    for (const name of ['offset', 'count'] as const) {
      const b = this.limits[name].bounds;
      const input = this.q<HTMLInputElement>(name);
      if (b?.min !== undefined) input.min = String(b.min);
      if (b?.max !== undefined) input.max = String(b.max);
      if (name === 'offset' && b?.min !== undefined) input.step = '0.05';
      this.checkField(name);
    }
  }

  /** Checks one number field against its limits and shows or clears its message; returns
   * the message (null when the value fits or no limits are known). */
  private checkField(name: 'offset' | 'count'): string | null {
    const { bounds, label, unit } = this.limits[name];
    const input = this.q<HTMLInputElement>(name);
    const box = this.q<HTMLElement>(`${name}Error`);
    const skip = name === 'count' && this.q<HTMLInputElement>('modePick').checked;
    const why = bounds && !skip ? outOfBounds(input.value, bounds, unit) : null;
    const msg = why ? `${label} ${why}` : null;
    input.classList.toggle('invalid', msg !== null);
    input.setAttribute('aria-invalid', String(msg !== null));
    box.textContent = msg ?? '';
    box.hidden = msg === null;
    return msg;
  }

  private renderStations(): void {
    const stations = this.store.map?.stations ?? [];
    for (const key of ['fromStation', 'toStation']) {
      const sel = this.q<HTMLSelectElement>(key);
      sel.replaceChildren(h('option', { value: '' }, stations.length ? '— or pick a station —' : 'no stations on this map'), ...stations.map((s) => h('option', { value: s.name }, `${s.name} ${cellText(s.cell)}`)));
      sel.disabled = stations.length === 0;
    }
  }

  /** Redraws the robot checkboxes (called when the robot set changes). */
  renderRobots(): void {
    const box = this.q<HTMLElement>('robotBoxes');
    const ids = [...this.store.robots.keys()].sort((a, b) => a.localeCompare(b, undefined, { numeric: true }));
    if ([...box.querySelectorAll('input')].map((i) => i.value).join(',') === ids.join(',')) return;
    const checked = new Set([...box.querySelectorAll('input:checked')].map((i) => (i as HTMLInputElement).value));
    box.replaceChildren(
      ...ids.map((id) => {
        const cb = h('input', { type: 'checkbox', value: id, 'data-testid': `robot-box-${id}` });
        cb.checked = checked.has(id);
        cb.onchange = () => {
          this.q<HTMLInputElement>('modePick').checked = true;
        };
        return h('label', { class: 'inline chip' }, cb, ` ${id}`);
      }),
    );
  }

  setPickMode(m: PickMode): void {
    this.pickMode = m;
    this.q<HTMLElement>('pickStart').classList.toggle('active', m === 'start');
    this.q<HTMLElement>('pickGoal').classList.toggle('active', m === 'goal');
    this.onPickMode?.(m);
  }

  /** A map click: fills the cell the pick mode asks for. Returns whether it was consumed. */
  mapClick(c: Cell | null): boolean {
    if (!this.pickMode || !c) return false;
    if (this.store.map?.blocked[c.y * this.store.map.width + c.x]) {
      this.toast(`Cell ${cellText(c)} is blocked`, 'error');
      return true;
    }
    this.setCell(this.pickMode, c);
    this.setPickMode(this.pickMode === 'start' ? 'goal' : null);
    return true;
  }

  private setCell(which: 'start' | 'goal', c: Cell | null): void {
    this.store.pick[which] = c;
    this.q<HTMLElement>(which === 'start' ? 'startText' : 'goalText').textContent = cellText(c);
    if (which === 'start') this.q<HTMLSelectElement>('fromStation').value = '';
    else this.q<HTMLSelectElement>('toStation').value = '';
    void this.dropPreview();
  }

  private pickStation(which: 'start' | 'goal', name: string): void {
    const s = this.store.map?.stations.find((st) => st.name === name);
    if (!s) return;
    this.store.pick[which] = s.cell;
    this.q<HTMLElement>(which === 'start' ? 'startText' : 'goalText').textContent = `${s.name} ${cellText(s.cell)}`;
    void this.dropPreview();
  }

  /** The robots the form asks for, leader first. */
  private chosenRobots(): RobotView[] {
    const all = [...this.store.robots.values()];
    const byId = new Map(all.map((r) => [r.id, r]));
    if (this.q<HTMLInputElement>('modePick').checked) {
      return [...this.q<HTMLElement>('robotBoxes').querySelectorAll('input:checked')]
        .map((i) => byId.get((i as HTMLInputElement).value))
        .filter((r): r is RobotView => r !== undefined);
    }
    const n = Math.max(1, Math.floor(Number(this.q<HTMLInputElement>('count').value) || 1));
    const start = this.store.pick.start;
    const busy = (r: RobotView): boolean => {
      const f = r.formationId ? this.store.formations.get(r.formationId) : undefined;
      return f !== undefined && !formationEnded(f.state);
    };
    const free = all.filter((r) => r.online && !busy(r) && r.pose);
    if (!start || !this.store.map) return free.slice(0, n);
    const m = this.store.map;
    const sx = m.originM.x + (start.x + 0.5) * m.cellSizeM;
    const sy = m.originM.y + (m.height - start.y - 0.5) * m.cellSizeM;
    const d = (r: RobotView): number => (r.pose ? Math.hypot(r.pose.x - sx, r.pose.y - sy) : Infinity);
    const chosen = free.sort((a, b) => d(a) - d(b)).slice(0, n);
    // Leader first: the member nearest the goal along free cells is at the front.
    const goal = this.store.pick.goal;
    if (!goal) return chosen;
    const dist = this.pathDistances(goal);
    const along = (r: RobotView): number => {
      const c = r.pose ? this.cellOf(r.pose.x, r.pose.y) : null;
      return c ? (dist[c.y * m.width + c.x] ?? Infinity) : Infinity;
    };
    return chosen.sort((a, b) => along(a) - along(b) || d(a) - d(b));
  }

  /** 4-connected step counts from `from` over free cells (Infinity where unreachable). */
  private pathDistances(from: Cell): Float64Array {
    const m = this.store.map;
    if (!m) return new Float64Array(0);
    const dist = new Float64Array(m.width * m.height).fill(Infinity);
    const queue = [from];
    dist[from.y * m.width + from.x] = 0;
    for (let i = 0; i < queue.length; i++) {
      const c = queue[i] as Cell;
      const dc = dist[c.y * m.width + c.x] as number;
      for (const [dx, dy] of [[1, 0], [-1, 0], [0, 1], [0, -1]] as const) {
        const x = c.x + dx;
        const y = c.y + dy;
        if (x < 0 || y < 0 || x >= m.width || y >= m.height) continue;
        const k = y * m.width + x;
        if (m.blocked[k] || (dist[k] as number) <= dc + 1) continue;
        dist[k] = dc + 1;
        queue.push({ x, y });
      }
    }
    return dist;
  }

  /** The cell under a world point. */
  private cellOf(x: number, y: number): Cell | null {
    const m = this.store.map;
    if (!m) return null;
    const cx = Math.floor((x - m.originM.x) / m.cellSizeM);
    const cy = m.height - 1 - Math.floor((y - m.originM.y) / m.cellSizeM);
    return cx >= 0 && cy >= 0 && cx < m.width && cy < m.height ? { x: cx, y: cy } : null;
  }

  /** Sets From to the cell the leader stands on: with a goal picked, the free robot at the
   * front (nearest the goal along free cells); else the first chosen or first free robot. */
  startAtLeader(): void {
    const goal = this.store.pick.goal;
    const m = this.store.map;
    let leader: RobotView | undefined;
    if (goal && m && !this.q<HTMLInputElement>('modePick').checked) {
      const dist = this.pathDistances(goal);
      let best = Infinity;
      for (const r of this.store.robots.values()) {
        const f = r.formationId ? this.store.formations.get(r.formationId) : undefined;
        const c = r.pose ? this.cellOf(r.pose.x, r.pose.y) : null;
        const dc = c ? (dist[c.y * m.width + c.x] ?? Infinity) : Infinity;
        if (r.online && !(f && !formationEnded(f.state)) && dc < best) {
          best = dc;
          leader = r;
        }
      }
    }
    leader ??= this.chosenRobots()[0] ?? [...this.store.robots.values()].find((r) => r.pose);
    const c = leader?.pose ? this.cellOf(leader.pose.x, leader.pose.y) : null;
    if (!c) {
      this.toast('No robot with a pose yet', 'error');
      return;
    }
    this.setCell('start', c);
  }

  private placeBody(which: 'start' | 'goal'): Place | null {
    const sel = this.q<HTMLSelectElement>(which === 'start' ? 'fromStation' : 'toStation').value;
    if (sel) return sel;
    const c = this.store.pick[which];
    return c ? [c.x, c.y] : null;
  }

  private async dropPreview(): Promise<void> {
    // A preview reserved nothing: forgetting it is all there is to do.
    this.store.setPreview(null);
    this.q<HTMLElement>('info').textContent = '';
  }

  /** Plans the route from the picked start to goal as a dry run (nothing is reserved) and
   * shows it. */
  async preview(): Promise<RouteView | null> {
    const { start, goal } = this.store.pick;
    if (!start || !goal) {
      this.toast('Pick a start and a goal first', 'error');
      return null;
    }
    if (this.store.preview) return this.store.preview;
    try {
      const r = routePreview(await post('/routes/preview', { body: { start: [start.x, start.y], goal: [goal.x, goal.y] } }));
      this.store.setPreview(r);
      this.q<HTMLElement>('info').textContent = `Route preview: ${r.cells.length} cells, ${r.waypoints.length} waypoints, cost ${r.cost.toFixed(2)} (nothing reserved yet)`;
      return r;
    } catch (e) {
      const msg = e instanceof ApiError ? (e.code === 'no_path' ? 'No free path between these cells' : e.message) : String(e);
      this.q<HTMLElement>('info').textContent = msg;
      this.toast(msg, 'error');
      return null;
    }
  }

  private async clear(): Promise<void> {
    await this.dropPreview();
    this.setCell('start', null);
    this.setCell('goal', null);
    this.setPickMode(null);
  }

  /** Submits the form as a task. */
  async submit(): Promise<void> {
    const invalid = (['offset', 'count'] as const).map((n) => [n, this.checkField(n)] as const).find(([, m]) => m !== null);
    if (invalid) {
      this.q<HTMLInputElement>(invalid[0]).focus();
      this.toast(invalid[1] ?? 'Check the form', 'error');
      return;
    }
    const spacing = Number(this.q<HTMLInputElement>('offset').value) || 0.25;
    const topology = this.q<HTMLSelectElement>('topology').value as Topology;
    const btn = this.q<HTMLButtonElement>('submit');
    btn.disabled = true;
    try {
      const from = this.placeBody('start');
      const to = this.placeBody('goal');
      if (!from || !to) throw new ApiError(0, 'form', 'Pick From and To (cells or stations)');
      const picked = this.q<HTMLInputElement>('modePick').checked;
      const robots = picked ? this.chosenRobots().map((r) => Number(r.id)) : Math.max(1, Math.floor(Number(this.q<HTMLInputElement>('count').value) || 1));
      if (Array.isArray(robots) && robots.length === 0) throw new ApiError(0, 'form', 'Choose at least one robot');
      await this.dropPreview();
      const body: TaskSpec = {
        from,
        to,
        robots,
        topology,
        offset_m: spacing,
        return_trip: this.q<HTMLInputElement>('ret').checked,
        priority: Math.round(Number(this.q<HTMLInputElement>('priority').value) || 0),
      };
      const t = taskView(await post('/tasks', { body }));
      this.toast(`Task ${t.id} submitted`, 'ok');
      this.setCell('start', null);
      this.setCell('goal', null);
      await this.refresh();
    } catch (e) {
      this.toast(e instanceof Error ? e.message : String(e), 'error');
    } finally {
      btn.disabled = false;
    }
  }

  /** Reloads routes, formations and tasks over REST. */
  async refresh(): Promise<void> {
    try {
      const [routes, formations, tasks] = await Promise.all([get('/routes'), get('/formations'), get('/tasks')]);
      this.store.setRoutes(routes.map(routeView));
      this.store.setFormations(formations.map(formationView));
      this.store.setTasks(tasks.map(taskView));
    } catch {
      // The connection banner reports an unreachable server.
    }
  }

  private async act(call: () => Promise<unknown>, label: string): Promise<void> {
    try {
      await call();
      this.toast(label, 'ok');
    } catch (e) {
      this.toast(e instanceof Error ? e.message : String(e), 'error');
    }
    await this.refresh();
  }

  private listKey = '';

  /** The robots of `ids` that are lost and those that are offline (for the task cards). */
  private troubles(ids: string[]): { lost: string[]; offline: string[] } {
    const now = performance.now();
    const lost: string[] = [];
    const offline: string[] = [];
    for (const id of ids) {
      const r = this.store.robots.get(id);
      if (!r || now - (this.store.seenAt.get(id) ?? -Infinity) > NO_DATA_MS) continue;
      if (!r.online) offline.push(id);
      else if (poseLost(r)) lost.push(id);
    }
    return { lost, offline };
  }

  /** A card's line naming its lost and offline robots, or nothing. */
  private troubleLine(ids: string[]): HTMLElement | string {
    const { lost, offline } = this.troubles(ids);
    const parts = [lost.length ? `${robotList(lost)} lost (not seen by the camera)` : '', offline.length ? `${robotList(offline)} offline` : ''].filter(Boolean);
    return parts.length ? h('div', { class: 'reason bad small', 'data-testid': 'op-trouble' }, `${parts.join('; ')}: ${ids.length > 1 ? 'the formation waits' : 'it waits'}`) : '';
  }

  private renderList(): void {
    // Telemetry updates formations at 10 Hz; rebuild the list only when something shown
    // changed, so buttons stay put under the pointer.
    const key = JSON.stringify([
      [...this.store.tasks.values()].map((t) => [t.id, t.state, t.progress.toFixed(3), t.reason, t.robots, taskEnded(t.state) ? null : this.troubles(t.robots)]),
      [...this.store.formations.values()].map((f) => [f.id, f.state, f.progress.toFixed(3), f.members, f.blocked]),
    ]);
    if (key === this.listKey) return;
    this.listKey = key;
    const rows: HTMLElement[] = [];
    const state = (s: string): HTMLElement => h('span', { class: `state state-${s}` }, s);
    const bar = (p: number, stuck = false): HTMLElement => {
      const b = h('div', { class: stuck ? 'progress stuck' : 'progress' }, h('div', { class: 'progress-fill' }));
      (b.firstChild as HTMLElement).style.width = `${Math.round(Math.min(1, Math.max(0, p)) * 100)}%`;
      return b;
    };
    for (const t of [...this.store.tasks.values()].reverse()) {
      const btns: HTMLElement[] = [];
      const s = t.state;
      const params = { params: { id: Number(t.id) } };
      if (!taskEnded(s)) {
        if (s === 'paused') btns.push(this.button('Resume', () => this.act(() => post('/tasks/{id}/resume', params), `Task ${t.id} resumed`)));
        btns.push(this.button('Cancel', () => this.act(() => post('/tasks/{id}/cancel', params), `Task ${t.id} cancelled`), 'danger'));
      }
      rows.push(
        h(
          'div',
          { class: 'op', 'data-testid': `task-${t.id}`, 'data-state': s },
          h('div', { class: 'op-head' }, h('b', {}, `Task ${t.id}`), state(t.state), h('span', { class: 'muted' }, `${t.from} → ${t.to}${t.robots.length ? ` · robots ${t.robots.join(' → ')}` : ''}`)),
          bar(t.progress, t.state === 'blocked'),
          t.reason ? h('div', { class: t.state === 'blocked' || t.state === 'failed' ? 'reason bad small' : 'reason muted small', 'data-testid': `task-${t.id}-reason` }, t.reason) : '',
          taskEnded(s) ? '' : this.troubleLine(t.robots),
          h('div', { class: 'row' }, ...btns),
        ),
      );
    }
    for (const f of [...this.store.formations.values()].reverse()) {
      const s = f.state;
      const params = { params: { id: Number(f.id) } };
      const btns: HTMLElement[] = [];
      if (s === 'created') btns.push(this.button('Start', () => this.act(() => post('/formations/{id}/start', params), `Formation ${f.id} started`), 'primary'));
      if (s === 'running') btns.push(this.button('Pause', () => this.act(() => post('/formations/{id}/pause', params), `Formation ${f.id} paused`)));
      if (s === 'paused') btns.push(this.button('Resume', () => this.act(() => post('/formations/{id}/resume', params), `Formation ${f.id} resumed`), 'primary'));
      if (!formationEnded(s)) btns.push(this.button('Abort', () => this.act(() => post('/formations/{id}/abort', params), `Formation ${f.id} aborted`), 'danger'));
      rows.push(
        h(
          'div',
          { class: 'op', 'data-testid': `formation-${f.id}`, 'data-state': s },
          h(
            'div',
            { class: 'op-head' },
            h('b', {}, `Formation ${f.id}`),
            state(f.state),
            f.blocked && !formationEnded(s) ? state('blocked') : '',
            h('span', { class: 'muted' }, `robots ${f.members.join(' → ')}`),
          ),
          bar(f.progress, f.blocked !== null && !formationEnded(s)),
          f.blocked && !formationEnded(s) ? h('div', { class: 'reason bad small' }, f.blocked) : '',
          h('div', { class: 'row' }, ...btns),
        ),
      );
    }
    this.listRoot.replaceChildren(...(rows.length ? rows : [h('div', { class: 'empty' }, 'No tasks or formations yet. Pick a start and a goal on the map.')]));
  }

  private button(label: string, fn: () => Promise<void>, kind = ''): HTMLButtonElement {
    const b = h('button', { class: `btn small ${kind}`, type: 'button', 'data-action': label.toLowerCase() }, label);
    b.onclick = () => {
      b.disabled = true;
      void fn().finally(() => (b.disabled = false));
    };
    return b;
  }
}
