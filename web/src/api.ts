// REST client for the server's /api/v1, typed by `src/generated/api.d.ts` (generated from
// api-spec/openapi.yaml): a path, its path parameters, its request body and its reply all
// come from the spec, so a renamed path or field fails `tsc`. Errors carry the server's
// `{error, message}` body.

import { authHeaders, signIn, token, withToken } from './auth';
import type { components, paths } from './generated/api';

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

type Method = 'get' | 'post' | 'put' | 'delete';
/** The operation behind `method path` in the spec. */
type Op<P extends keyof paths, M extends Method> = NonNullable<paths[P][M]>;
/** The spec's paths that have `method`, without the `/api/v1` prefix. */
type PathOf<M extends Method> = {
  [P in keyof paths]: [Op<P, M>] extends [never] ? never : P extends `${typeof API}${infer Rest}` ? Rest : never;
}[keyof paths];
/** The full spec path of a path under /api/v1. */
type Full<P extends string> = `${typeof API}${P}` & keyof paths;
type Json<R, S extends number> = R extends { [K in S]: { content: { 'application/json': infer T } } } ? T : never;
/** The JSON body of an operation's success reply (`null` for 204 No Content). */
export type Reply<O> = O extends { responses: infer R }
  ? R extends { 204: unknown }
    ? null
    : Json<R, 200> | Json<R, 201>
  : never;
/** Path parameters, query parameters and request body of an operation, as one argument
 * (omitted when empty). */
type Args<O> = (O extends { parameters: { path: infer Q } } ? { params: Q } : { params?: never }) &
  (O extends { parameters: { query?: infer Q } } ? { query?: Q } : { query?: never }) &
  (O extends { requestBody: { content: { 'application/json': infer B } } } ? { body: B } : { body?: never });
type ArgList<O> = object extends Args<O> ? [args?: Args<O>] : [args: Args<O>];

/** `/tasks/{id}/cancel` with `{id: 3}` → `/tasks/3/cancel`. */
function fill(path: string, params: Record<string, string | number> | undefined): string {
  return path.replace(/\{(\w+)\}/g, (_, k: string) => {
    const v = params?.[k];
    if (v === undefined) throw new Error(`missing path parameter ${k} of ${path}`);
    return encodeURIComponent(String(v));
  });
}

/** The server's error body, when the reply has one. */
type ErrorBody = components['schemas']['ErrorBody'];

/** `fetch` with the session's token; a 401 shows the sign-in and, once a token is entered,
 * sends the request again (the server carried nothing out). */
export async function authedFetch(url: string, init: RequestInit = {}): Promise<Response> {
  for (;;) {
    const sent = token();
    const res = await fetch(url, { ...init, headers: { ...(init.headers as Record<string, string> | undefined), ...authHeaders() } });
    if (res.status !== 401) return res;
    await signIn(sent !== null);
  }
}

/** `?a=1&b=x` of the defined values of `query` ('' for none). */
function search(query: Record<string, unknown> | undefined): string {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(query ?? {})) if (v !== undefined && v !== null) q.set(k, String(v));
  const text = q.toString();
  return text ? `?${text}` : '';
}

async function request(method: Method, path: string, args: { params?: unknown; query?: unknown; body?: unknown } | undefined): Promise<unknown> {
  const url = API + fill(path, args?.params as Record<string, string | number> | undefined) + search(args?.query as Record<string, unknown> | undefined);
  const body = args?.body;
  let res: Response;
  try {
    res = await authedFetch(url, {
      method: method.toUpperCase(),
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
    // Every error the server sends is an `ErrorBody`; a proxy or a crash may send anything.
    const e = json as Partial<ErrorBody> | null;
    const code = typeof e?.error === 'string' ? e.error : `http_${res.status}`;
    const message = typeof e?.message === 'string' ? e.message : text || res.statusText;
    throw new ApiError(res.status, code, message);
  }
  return json;
}

/** GET `path` under /api/v1. */
export function get<P extends PathOf<'get'>>(path: P, ...args: ArgList<Op<Full<P>, 'get'>>): Promise<Reply<Op<Full<P>, 'get'>>> {
  return request('get', path, args[0]) as Promise<Reply<Op<Full<P>, 'get'>>>;
}

/** POST to `path` under /api/v1. */
export function post<P extends PathOf<'post'>>(path: P, ...args: ArgList<Op<Full<P>, 'post'>>): Promise<Reply<Op<Full<P>, 'post'>>> {
  return request('post', path, args[0]) as Promise<Reply<Op<Full<P>, 'post'>>>;
}

/** DELETE `path` under /api/v1. */
export function del<P extends PathOf<'delete'>>(path: P, ...args: ArgList<Op<Full<P>, 'delete'>>): Promise<Reply<Op<Full<P>, 'delete'>>> {
  return request('delete', path, args[0]) as Promise<Reply<Op<Full<P>, 'delete'>>>;
}

/** The WebSocket URL of `path` under /api/v1, on the page's own host, with the session's
 * token (read each time: pass the function to a socket so a reconnect uses a new token). */
export function wsUrl(path: PathOf<'get'>): string {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  return withToken(`${proto}//${location.host}${API}${path}`);
}
