// Render benchmark (`?bench=N`): N synthetic robots in formations on a generated map, fed at
// 10 Hz like the server's telemetry, no server needed. `npm run bench` loads it in Chromium
// and reads `window.convoy.renderStats()`.

import type { MapRenderer } from './mapview';
import type { Store } from './store';
import type { RobotView } from './model';

/** Starts feeding `n` synthetic robots into the store. */
export function startBench(store: Store, renderer: MapRenderer, n: number): void {
  const width = 60;
  const height = 36;
  const blocked = new Uint8Array(width * height);
  for (let y = 3; y < height - 3; y += 6) for (let x = 4; x < width - 4; x++) if (x % 12 !== 0) blocked[y * width + x] = 1;
  store.setMap({ name: `bench-${n}`, width, height, cellSizeM: 0.353, originM: { x: 0, y: 0 }, blocked, stations: [{ name: 'A', cell: { x: 1, y: 1 } }] });
  const routes = Math.ceil(n / 4);
  const wM = width * 0.353;
  const hM = height * 0.353;
  store.setRoutes(
    Array.from({ length: routes }, (_, k) => ({
      id: `r${k}`,
      cells: Array.from({ length: 30 }, (_, i) => ({ x: (i + k * 3) % width, y: (k * 2 + 1) % height })),
      waypoints: Array.from({ length: 8 }, (_, i) => ({ x: ((i + 1) * wM) / 9, y: hM - ((k * 2 + 1.5) % height) * 0.353 })),
      cost: 29,
    })),
  );
  store.setFormations(
    Array.from({ length: routes }, (_, k) => {
      const members = Array.from({ length: 4 }, (_, i) => String(k * 4 + i)).filter((id) => Number(id) < n);
      return { id: `f${k}`, routeId: `r${k}`, members, links: members.slice(1).map((m, i) => [members[i] as string, m] as [string, string]), state: 'running', progress: 0.5, blocked: null };
    }),
  );
  const tick = (): void => {
    const now = performance.now();
    const t = now / 1000;
    for (let i = 0; i < n; i++) {
      const k = Math.floor(i / 4);
      const phase = k * 0.7 - (i % 4) * 0.12;
      const r = Math.min(wM, hM) * (0.15 + 0.3 * ((k % 5) / 5));
      const cx = wM / 2 + Math.cos(k) * wM * 0.15;
      const cy = hM / 2 + Math.sin(k) * hM * 0.15;
      const a = t * 0.3 + phase;
      const robot: RobotView = {
        id: String(i),
        markerId: i,
        pose: { x: cx + r * Math.cos(a), y: cy + r * Math.sin(a), theta: a + Math.PI / 2 },
        poseAgeMs: 20,
        link: 'online',
        online: true,
        v: 0.3 * r,
        omega: 0.3,
        error: { x: 0.01 * Math.sin(t), y: 0.005, theta: 0.02 },
        wheels: { left: 3, right: 3.2 },
        formationId: `f${k}`,
        status: "driving",
        statusReason: null,
      };
      store.updateRobot(robot, now);
    }
    renderer.noteArrival(now);
  };
  tick();
  window.setInterval(tick, 100);
}
