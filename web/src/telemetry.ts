// Telemetry frames (`GET /api/v1/telemetry`, api-spec/asyncapi.yaml) → store updates.

import type { Store } from './store';
import { arr, eventView, formationView, mapView, obj, robotView, routeView, str } from './wire';

/** Applies one WebSocket text frame; returns true if it carried robot poses. */
export function handleTelemetry(store: Store, text: string, now: number): boolean {
  let msg: unknown;
  try {
    msg = JSON.parse(text);
  } catch {
    return false;
  }
  const o = obj(msg);
  if (!o) return false;
  const kind = (str(o, 'type', 'kind') ?? '').toLowerCase();

  if (kind.includes('lag') || kind.includes('skip')) {
    const n = typeof o.skipped === 'number' ? o.skipped : 1;
    store.skipped += n;
    return false;
  }
  if (kind === 'event' || obj(o.event) || (typeof o.event === 'string' && !Array.isArray(o.robots))) {
    const e = eventView(o, now);
    if (e) {
      store.pushEvent(e);
      if (/estop|emergency/i.test(e.kind)) store.reportEstop(!/clear/i.test(e.kind), now);
    }
    return false;
  }

  const body = obj(o.snapshot) ?? obj(o.data) ?? o;
  let poses = false;
  // A snapshot carries the map, the routes (replacing ours) and a telemetry frame.
  if (kind === 'snapshot') {
    const m = mapView(body.map);
    if (m) store.setMap(m);
    if (Array.isArray(body.routes)) {
      store.setRoutes(arr(body.routes).map(routeView).filter((r) => r !== null && r.id !== store.preview?.id) as NonNullable<ReturnType<typeof routeView>>[]);
    }
    if (Array.isArray(body.formations)) {
      store.setFormations(arr(body.formations).map(formationView).filter((f) => f !== null) as NonNullable<ReturnType<typeof formationView>>[]);
    }
  }
  const robots = Array.isArray(body.robots) ? body.robots : obj(body.robots) ? Object.entries(obj(body.robots) ?? {}).map(([id, r]) => ({ id, ...(obj(r) ?? {}) })) : [];
  for (const r of robots) {
    const v = robotView(r);
    if (v) {
      store.updateRobot(v, now);
      poses = poses || v.pose !== null;
    }
  }
  if (Array.isArray(body.formations)) {
    for (const f of body.formations) {
      const fv = formationView(f);
      if (!fv) continue;
      const prev = store.formations.get(fv.id);
      // Telemetry progress frames may be partial: keep what REST told us.
      store.upsertFormation({
        ...fv,
        members: fv.members.length ? fv.members : (prev?.members ?? []),
        links: fv.links.length ? fv.links : (prev?.links ?? []),
        routeId: fv.routeId ?? prev?.routeId ?? null,
        state: fv.state !== 'unknown' ? fv.state : (prev?.state ?? 'unknown'),
      });
    }
  }
  const estop = body.estop ?? body.e_stop ?? obj(body.telemetry)?.estop;
  if (typeof estop === 'boolean') store.reportEstop(estop, now);
  if (robots.length > 0) {
    store.frames++;
    store.emit('telemetry');
  }
  return poses;
}
