// REST client for the server's /api/v1. Errors carry the server's `{error, message}` body.

/** Base of every REST and WebSocket path. */
export const API = '/api/v1';

/** A failed request: HTTP status plus the server's error code and message. */
export class ApiError extends Error {
  constructor(
    readonly status: number,
    readonly code: string,
    message: string,
  ) {
    super(message);
  }
}

async function request(method: string, path: string, body?: unknown): Promise<unknown> {
  let res: Response;
  try {
    res = await fetch(API + path, {
      method,
      headers: body === undefined ? {} : { 'content-type': 'application/json' },
      body: body === undefined ? undefined : JSON.stringify(body),
    });
  } catch (e) {
    throw new ApiError(0, 'network', `server unreachable (${String(e)})`);
  }
  const text = await res.text();
  let json: unknown = null;
  if (text) {
    try {
      json = JSON.parse(text);
    } catch {
      json = null;
    }
  }
  if (!res.ok) {
    const o = json && typeof json === 'object' ? (json as Record<string, unknown>) : {};
    const code = typeof o.error === 'string' ? o.error : `http_${res.status}`;
    const message = typeof o.message === 'string' ? o.message : text || res.statusText;
    throw new ApiError(res.status, code, message);
  }
  return json;
}

/** GET `path` under /api/v1. */
export const get = (path: string): Promise<unknown> => request('GET', path);
/** POST `body` to `path` under /api/v1. */
export const post = (path: string, body: unknown = {}): Promise<unknown> => request('POST', path, body);
/** DELETE `path` under /api/v1. */
export const del = (path: string): Promise<unknown> => request('DELETE', path);

/** GET that answers null on 404 (an API not in this server build). */
export async function getOptional(path: string): Promise<unknown | null> {
  try {
    return await get(path);
  } catch (e) {
    if (e instanceof ApiError && (e.status === 404 || e.status === 405)) return null;
    throw e;
  }
}

/** The WebSocket URL of `path` under /api/v1, on the page's own host. */
export function wsUrl(path: string): string {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  return `${proto}//${location.host}${API}${path}`;
}
