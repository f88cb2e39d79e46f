// Test harness: a headless Debian Chromium (playwright-core, no browser download), a real
// `convoy serve` in simulated mode on a free loopback port, and a static server for dist/
// (used by the render benchmark, which needs no backend).

import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, readFileSync, existsSync, statSync, writeFileSync } from 'node:fs';
import { createServer } from 'node:http';
import { createServer as netServer } from 'node:net';
import { tmpdir } from 'node:os';
import { dirname, extname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

export const WEB = resolve(dirname(fileURLToPath(import.meta.url)), '..');
export const ROOT = resolve(WEB, '..');
export const SCREENSHOTS = join(ROOT, 'artifacts', 'screenshots');
export const CONVOY = process.env.CONVOY_BIN ?? join(ROOT, 'target', 'release', 'convoy');

/** A free loopback TCP port. */
export function freePort() {
  return new Promise((ok, fail) => {
    const s = netServer();
    s.once('error', fail);
    s.listen(0, '127.0.0.1', () => {
      const { port } = s.address();
      s.close(() => ok(port));
    });
  });
}

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** Polls `fn` until it returns a truthy value or `ms` pass; throws `what` on timeout. */
export async function waitFor(fn, ms, what) {
  const end = Date.now() + ms;
  let last;
  while (Date.now() < end) {
    try {
      last = await fn();
      if (last) return last;
    } catch (e) {
      last = e;
    }
    await sleep(100);
  }
  throw new Error(`timed out after ${ms} ms waiting for ${what} (last: ${last instanceof Error ? last.message : JSON.stringify(last)})`);
}

/** Starts `convoy serve` (on `port`, default a free one) with a fresh database, extra
 * command-line `args` and a TOML `config` (text) if given; resolves once /health answers. */
export async function startServer({ port: wanted, args = [], config } = {}) {
  if (!existsSync(CONVOY)) throw new Error(`${CONVOY} missing: run cargo build --release --bin convoy`);
  if (!existsSync(join(WEB, 'dist', 'index.html'))) throw new Error('web/dist missing: run npm run build');
  const port = wanted ?? (await freePort());
  const dir = mkdtempSync(join(tmpdir(), 'convoy-web-'));
  const url = `http://127.0.0.1:${port}`;
  const extra = [...args];
  if (config !== undefined) {
    writeFileSync(join(dir, 'convoy.toml'), config);
    extra.push('--config', join(dir, 'convoy.toml'));
  }
  const proc = spawn(CONVOY, ['serve', '--bind', `127.0.0.1:${port}`, '--db', join(dir, 'convoy.db'), ...extra], {
    cwd: ROOT,
    stdio: ['ignore', 'pipe', 'pipe'],
    env: { ...process.env, RUST_LOG: process.env.RUST_LOG ?? 'warn' },
  });
  let log = '';
  proc.stdout.on('data', (d) => (log += d));
  proc.stderr.on('data', (d) => (log += d));
  const exited = new Promise((r) => proc.once('exit', r));
  try {
    await waitFor(async () => {
      if (proc.exitCode !== null) throw new Error(`convoy serve exited ${proc.exitCode}: ${log}`);
      const res = await fetch(`${url}/api/v1/health`);
      return res.ok;
    }, 30000, 'GET /api/v1/health');
  } catch (e) {
    proc.kill('SIGKILL');
    throw e;
  }
  return {
    url,
    log: () => log,
    async stop() {
      if (proc.exitCode === null) proc.kill('SIGTERM');
      const t = setTimeout(() => proc.kill('SIGKILL'), 5000);
      await exited;
      clearTimeout(t);
    },
  };
}

const TYPES = { '.html': 'text/html', '.js': 'text/javascript', '.css': 'text/css', '.map': 'application/json', '.svg': 'image/svg+xml' };

/** Serves web/dist on a free port (no API behind it). */
export async function serveDist() {
  const dist = join(WEB, 'dist');
  const server = createServer((req, res) => {
    const path = new URL(req.url ?? '/', 'http://x').pathname;
    let file = join(dist, path === '/' ? 'index.html' : path);
    if (!file.startsWith(dist) || !existsSync(file) || statSync(file).isDirectory()) file = join(dist, 'index.html');
    res.writeHead(200, { 'content-type': TYPES[extname(file)] ?? 'application/octet-stream' });
    res.end(readFileSync(file));
  });
  const port = await freePort();
  await new Promise((r) => server.listen(port, '127.0.0.1', r));
  return { url: `http://127.0.0.1:${port}`, stop: () => new Promise((r) => server.close(r)) };
}

/** Launches Debian's Chromium headless with a fresh profile. */
export async function launchBrowser() {
  const profile = mkdtempSync(join(tmpdir(), 'convoy-chromium-'));
  const args = [
    '--no-sandbox',
    '--disable-gpu',
    '--disable-background-networking',
    '--disable-component-update',
    '--disable-sync',
    '--no-first-run',
    '--disable-quic',
  ];
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
    headless: true,
    args,
    viewport: { width: 1600, height: 1300 },
  });
  return context;
}

/** Saves a screenshot of `page` as artifacts/screenshots/<name>.png. */
export async function screenshot(page, name, opts = {}) {
  mkdirSync(SCREENSHOTS, { recursive: true });
  const path = join(SCREENSHOTS, `${name}.png`);
  await page.screenshot({ path, ...opts });
  return path;
}
