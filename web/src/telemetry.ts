// Telemetry messages (`GET /api/v1/telemetry`, the spec's `WsMessage`) → store updates.

import type { Store } from './store';
import { eventView, formationView, mapView, robotView, routeView, withProgress, type WireMessage } from './wire';

/** Applies one WebSocket text frame; returns true if it carried robot poses. */
export function handleTelemetry(store: Store, text: string, now: number): boolean {
  let msg: WireMessage;
  try {
    msg = JSON.parse(text) as WireMessage;
  } catch {
    return false;
  }
  switch (msg.type) {
    case 'lagged':
      store.skipped += msg.skipped;
      return false;
    case 'event': {
      const e = eventView(msg, now);
      store.pushEvent(e);
      if (msg.event.kind === 'estop_engaged' || msg.event.kind === 'estop_cleared') {
        store.reportEstop(msg.event.kind === 'estop_engaged', now);
      }
      return false;
    }
    case 'snapshot':
      // The full state: the map, the routes (replacing ours, except the form's preview),
      // the formations and the latest telemetry frame.
      store.setMap(mapView(msg.map));
      store.setRoutes(msg.routes.map(routeView).filter((r) => r.id !== store.preview?.id));
      store.setFormations(msg.formations.map(formationView));
      return applyFrame(store, msg.telemetry, now);
    case 'telemetry':
      return applyFrame(store, msg, now);
    default:
      // A message type this build does not know (a newer server): ignored.
      return false;
  }
}

type Frame = Extract<WireMessage, { type: 'snapshot' }>['telemetry'];

/** One telemetry frame: robots, formation progress, e-stop. */
function applyFrame(store: Store, frame: Frame, now: number): boolean {
  // The e-stop first: formations paused in this frame are then known as paused by it.
  store.reportEstop(frame.estop, now);
  let poses = false;
  for (const r of frame.robots) {
    const v = robotView(r);
    store.updateRobot(v, now);
    poses = poses || v.pose !== null;
  }
  for (const p of frame.formations) {
    // Frames carry progress only; members, links and route come with the formation itself
    // (snapshot or `GET /formations`), which the next REST refresh brings for a new one.
    const f = store.formations.get(String(p.id));
    if (f) store.upsertFormation(withProgress(f, p));
  }
  if (frame.robots.length > 0) {
    store.frames++;
    store.emit('telemetry');
  }
  return poses;
}
