// A WebSocket that reconnects by itself with exponential backoff and jitter, and reports
// its state so the page can show "connection lost — reconnecting".

/** Connection state of a `ReconnectingSocket`. */
export type SocketState =
  | { kind: 'connecting'; attempt: number }
  | { kind: 'open' }
  | { kind: 'waiting'; attempt: number; retryAt: number };

/** Options of a `ReconnectingSocket`. */
export interface SocketOptions {
  /** The URL, or a function giving it at each (re)connect (e.g. with a new token). */
  url: string | (() => string);
  binary?: boolean;
  onMessage: (data: string | ArrayBuffer) => void;
  onState?: (s: SocketState) => void;
  /** First retry delay, ms (doubles each failure up to `maxDelayMs`). */
  minDelayMs?: number;
  maxDelayMs?: number;
  /** No message for this long on an open socket counts as lost (0 = never). */
  staleMs?: number;
}

/** A self-healing WebSocket. */
export class ReconnectingSocket {
  private ws: WebSocket | null = null;
  private attempt = 0;
  private timer: number | undefined;
  private watchdog: number | undefined;
  private lastMessage = 0;
  private closed = false;
  state: SocketState = { kind: 'connecting', attempt: 0 };

  constructor(private readonly opts: SocketOptions) {
    this.connect();
  }

  /** Sends a text message if open; returns whether it was sent. */
  send(text: string): boolean {
    if (this.ws?.readyState === WebSocket.OPEN) {
      this.ws.send(text);
      return true;
    }
    return false;
  }

  /** Closes for good (no reconnect). */
  close(): void {
    this.closed = true;
    window.clearTimeout(this.timer);
    window.clearInterval(this.watchdog);
    this.ws?.close();
    this.ws = null;
  }

  /** Drops the connection and reconnects now (used when the page comes back online). */
  reconnectNow(): void {
    if (this.closed || this.state.kind === 'open') return;
    window.clearTimeout(this.timer);
    this.connect();
  }

  private setState(s: SocketState): void {
    this.state = s;
    this.opts.onState?.(s);
  }

  private connect(): void {
    if (this.closed) return;
    this.setState({ kind: 'connecting', attempt: this.attempt });
    let ws: WebSocket;
    try {
      const url = typeof this.opts.url === 'function' ? this.opts.url() : this.opts.url;
      ws = new WebSocket(url);
    } catch {
      this.scheduleRetry();
      return;
    }
    if (this.opts.binary) ws.binaryType = 'arraybuffer';
    this.ws = ws;
    ws.onopen = () => {
      this.attempt = 0;
      this.lastMessage = performance.now();
      this.setState({ kind: 'open' });
      const stale = this.opts.staleMs ?? 0;
      if (stale > 0) {
        window.clearInterval(this.watchdog);
        this.watchdog = window.setInterval(() => {
          if (performance.now() - this.lastMessage > stale) ws.close();
        }, Math.max(250, stale / 4));
      }
    };
    ws.onmessage = (ev: MessageEvent) => {
      this.lastMessage = performance.now();
      this.opts.onMessage(ev.data as string | ArrayBuffer);
    };
    ws.onclose = () => {
      window.clearInterval(this.watchdog);
      if (this.ws === ws) this.ws = null;
      this.scheduleRetry();
    };
    ws.onerror = () => ws.close();
  }

  private scheduleRetry(): void {
    if (this.closed) return;
    this.attempt += 1;
    const min = this.opts.minDelayMs ?? 500;
    const max = this.opts.maxDelayMs ?? 8000;
    const base = Math.min(max, min * 2 ** (this.attempt - 1));
    const delay = base * (0.75 + Math.random() * 0.5);
    this.setState({ kind: 'waiting', attempt: this.attempt, retryAt: performance.now() + delay });
    this.timer = window.setTimeout(() => this.connect(), delay);
  }
}
