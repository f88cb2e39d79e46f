// Render benchmark: the live map with N synthetic robots (default 50) in headless Chromium.
// Prints JSON: frames per second of the rAF loop and p50/p99 of the time spent drawing one
// frame. `npm run bench` (after `npm run build`). Usage: node tests/bench-render.mjs [N] [seconds]

import { launchBrowser, screenshot, serveDist, sleep } from './harness.mjs';

const robots = Number(process.argv[2] ?? 50);
const seconds = Number(process.argv[3] ?? 5);
const site = await serveDist();
const browser = await launchBrowser();
try {
  const page = await browser.newPage();
  await page.goto(`${site.url}/?bench=${robots}`);
  await sleep(1500); // warm-up: JIT, layers
  const before = await page.evaluate(() => window.convoy.renderStats().frames);
  await page.evaluate(() => {
    const s = window.convoy.renderStats();
    s.drawMs.length = 0;
    s.intervalMs.length = 0;
  });
  const t0 = Date.now();
  await sleep(seconds * 1000);
  const stats = await page.evaluate(() => {
    const s = window.convoy.renderStats();
    return { frames: s.frames, draw: [...s.drawMs], interval: [...s.intervalMs] };
  });
  const elapsed = (Date.now() - t0) / 1000;
  const q = (a, p) => {
    const s = [...a].sort((x, y) => x - y);
    return s.length ? s[Math.min(s.length - 1, Math.floor(p * s.length))] : NaN;
  };
  await screenshot(page, `bench-${robots}-robots`);
  console.log(
    JSON.stringify({
      robots,
      seconds: elapsed,
      fps: (stats.frames - before) / elapsed,
      draw_p50_ms: +q(stats.draw, 0.5).toFixed(3),
      draw_p99_ms: +q(stats.draw, 0.99).toFixed(3),
      frame_interval_p99_ms: +q(stats.interval, 0.99).toFixed(3),
    }),
  );
} finally {
  await browser.close();
  await site.stop();
}
