// Sign-in: the server's bearer token (`convoy serve --token`), entered once and kept for the
// browser session (sessionStorage: gone when the tab closes, never sent to other sites). It
// goes on every REST request as `Authorization: Bearer …` and on both WebSockets as
// `?token=…` (browsers cannot set headers there). A 401 brings the sign-in back; the request
// that got it is sent again once a token is entered (a 401 means it was not carried out).

const KEY = 'convoy.token';

/** The token of this browser session, if one was entered. */
export function token(): string | null {
  try {
    return sessionStorage.getItem(KEY);
  } catch {
    return null;
  }
}

function store(t: string | null): void {
  try {
    if (t) sessionStorage.setItem(KEY, t);
    else sessionStorage.removeItem(KEY);
  } catch {
    // Storage disabled: the token lives until the page reloads.
  }
  memory = t;
}

let memory: string | null = null;

/** The headers that authenticate a REST request (none without a token). */
export function authHeaders(): Record<string, string> {
  const t = token() ?? memory;
  return t ? { authorization: `Bearer ${t}` } : {};
}

/** `url` with the token as its `token` query parameter (WebSocket upgrades). */
export function withToken(url: string): string {
  const t = token() ?? memory;
  if (!t) return url;
  return `${url}${url.includes('?') ? '&' : '?'}token=${encodeURIComponent(t)}`;
}

let pending: Promise<void> | null = null;
const listeners: Array<() => void> = [];

/** Calls `f` after every sign-in (e.g. to reconnect the WebSockets with the new token). */
export function onSignIn(f: () => void): void {
  listeners.push(f);
}

/** Shows the sign-in (once, however many requests were refused) and resolves when a token
 * has been entered. `refused` says the stored token was sent and refused. */
export function signIn(refused: boolean): Promise<void> {
  if (pending) return pending;
  const dialog = document.getElementById('signin');
  const form = document.getElementById('signin-form') as HTMLFormElement | null;
  const input = document.getElementById('signin-token') as HTMLInputElement | null;
  const note = document.getElementById('signin-note');
  if (!dialog || !form || !input) return Promise.reject(new Error('no sign-in form on the page'));
  if (refused) store(null);
  if (note) note.textContent = refused ? 'The server refused that token: enter it again.' : 'This server needs its access token.';
  dialog.hidden = false;
  input.value = '';
  input.focus();
  pending = new Promise<void>((resolve) => {
    form.onsubmit = (e) => {
      e.preventDefault();
      const t = input.value.trim();
      if (!t) return;
      store(t);
      dialog.hidden = true;
      pending = null;
      resolve();
      for (const f of listeners) f();
    };
  });
  return pending;
}

/** Forgets the token (the "Sign out" button). */
export function signOut(): void {
  store(null);
}
