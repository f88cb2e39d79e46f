// The events panel: the server's event log (`GET /api/v1/events`, read when the page opens
// and after every reconnect, so history survives a reload and a server restart) and the
// telemetry stream's live events, as lines, newest first. The `waypoint_reached` events of
// one formation that follow each other become one line ("formation 3: waypoints 1–25
// reached"), and problems (faults, aborts, e-stop, tasks failed or blocked) can be shown
// alone, so routine progress never pushes a fault out of view.

import { get } from './api';
import type { EventView } from './model';
import type { Store } from './store';
import { loggedEventView } from './wire';

/** Entries read from the log when the page opens. */
export const HISTORY_EVENTS = 300;
/** Problem entries read besides, so faults older than the newest entries still show. */
export const HISTORY_PROBLEMS = 100;

/** Reads the server's event log into the store: on the first call the newest entries and
 * the newest problems, later what came after the last entry read (events of a disconnect or
 * of a server restart). Failures leave the panel as it is (the connection banner says why). */
export async function loadEventHistory(store: Store): Promise<void> {
  try {
    if (store.lastLogId === null) {
      const [recent, problems] = await Promise.all([
        get('/events', { query: { limit: HISTORY_EVENTS } }),
        get('/events', { query: { kind: 'fault,aborted,estop_engaged', limit: HISTORY_PROBLEMS } }),
      ]);
      store.mergeEvents([...recent, ...problems].map(loggedEventView));
      if (store.lastLogId === null) store.lastLogId = 0;
    } else {
      store.mergeEvents((await get('/events', { query: { since: store.lastLogId, limit: 1000 } })).map(loggedEventView));
    }
  } catch {
    // Unreachable or refused: the live stream still fills the panel.
  }
}

/** One line of the panel: a single event, or a run of waypoints of one formation. */
export interface EventLine {
  /** Time of the newest event of the line (ms, performance clock). */
  at: number;
  kind: EventView['kind'];
  text: string;
  problem: boolean;
  /** For a run of waypoints: its formation and the first and last point reached (0-based). */
  waypoints: { formationId: string; first: number; last: number; count: number } | null;
}

/** Lines shown at most. */
export const MAX_LINES = 40;

/** The text of a run of waypoints ("formation 3: waypoints 1–25 of 28 reached"). */
function waypointText(w: NonNullable<EventLine['waypoints']>): string {
  const span = w.first === w.last ? `waypoint ${w.first + 1}` : `waypoints ${w.first + 1}–${w.last + 1}`;
  return `formation ${w.formationId}: ${span} of ${w.count} reached`;
}

/** Groups events (newest first) into lines (newest first). A waypoint joins the line of its
 * formation's previous waypoint when only other formations' waypoints came between them. */
export function groupEvents(events: EventView[]): EventLine[] {
  const lines: EventLine[] = [];
  // Walk oldest → newest so runs grow forwards; `open` are the lines of the waypoint runs
  // still open (no other kind of event since), by formation.
  let open = new Map<string, EventLine>();
  for (let i = events.length - 1; i >= 0; i--) {
    const e = events[i] as EventView;
    if (e.kind === 'waypoint_reached' && e.waypoint && e.formationId !== null) {
      const run = open.get(e.formationId);
      if (run?.waypoints && e.waypoint.index >= run.waypoints.last && e.waypoint.count === run.waypoints.count) {
        run.waypoints.last = e.waypoint.index;
        run.at = e.at;
        run.text = waypointText(run.waypoints);
        continue;
      }
      const w = { formationId: e.formationId, first: e.waypoint.index, last: e.waypoint.index, count: e.waypoint.count };
      const line: EventLine = { at: e.at, kind: e.kind, text: waypointText(w), problem: false, waypoints: w };
      lines.push(line);
      open.set(e.formationId, line);
      continue;
    }
    open = new Map();
    lines.push({ at: e.at, kind: e.kind, text: e.text, problem: e.problem, waypoints: null });
  }
  // A run that grew after later lines were added belongs at its newest event's place.
  lines.sort((a, b) => b.at - a.at);
  return lines;
}

/** The events panel with its "all / problems" filter. */
export class EventsPanel {
  private filter: 'all' | 'problems' = 'all';
  private readonly buttons: HTMLButtonElement[];

  constructor(
    private readonly list: HTMLElement,
    filterRoot: HTMLElement,
    private readonly store: Store,
  ) {
    this.buttons = (['all', 'problems'] as const).map((f) => {
      const b = document.createElement('button');
      b.type = 'button';
      b.className = 'tab';
      b.dataset.filter = f;
      b.textContent = f === 'all' ? 'All' : 'Problems';
      b.onclick = () => {
        this.filter = f;
        this.render();
      };
      return b;
    });
    filterRoot.replaceChildren(...this.buttons);
    store.on('events', () => this.render());
    this.render();
  }

  /** Redraws the list. */
  render(): void {
    for (const b of this.buttons) b.classList.toggle('active', b.dataset.filter === this.filter);
    const problems = this.store.events.filter((e) => e.problem).length;
    const pb = this.buttons[1];
    if (pb) pb.textContent = problems ? `Problems (${problems})` : 'Problems';
    const events = this.filter === 'all' ? this.store.events : this.store.events.filter((e) => e.problem);
    const lines = groupEvents(events).slice(0, MAX_LINES);
    if (lines.length === 0) {
      const li = document.createElement('li');
      li.className = 'empty';
      li.textContent = this.filter === 'all' ? 'No events yet.' : 'No problems reported.';
      this.list.replaceChildren(li);
      return;
    }
    this.list.replaceChildren(
      ...lines.map((e) => {
        const li = document.createElement('li');
        const at = new Date(performance.timeOrigin + e.at);
        const time = at.toDateString() === new Date().toDateString() ? at.toLocaleTimeString() : at.toLocaleString();
        li.innerHTML = '<span class="muted"></span> <b></b> <span></span>';
        (li.children[0] as HTMLElement).textContent = time;
        (li.children[1] as HTMLElement).textContent = e.waypoints ? 'waypoints' : e.kind;
        (li.children[2] as HTMLElement).textContent = e.text;
        li.className = e.problem ? 'bad' : e.kind === 'completed' ? 'ok' : '';
        li.dataset.kind = e.kind;
        return li;
      }),
    );
  }
}
