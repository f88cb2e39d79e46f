// The camera view: JPEG frames of the camera image with the virtual-environment overlay
// (grid, obstacles, route points, detected markers), one binary WebSocket message per frame
// from `GET /api/v1/camera`. A frame arriving while the previous one decodes replaces the
// pending one, so a slow browser shows the newest frame instead of falling behind.

import { wsUrl } from './api';
import { ReconnectingSocket, type SocketState } from './socket';

/** The camera panel. */
export class CameraView {
  private socket: ReconnectingSocket | null = null;
  private readonly ctx: CanvasRenderingContext2D;
  private pending: ArrayBuffer | null = null;
  private decoding = false;
  /** Frames decoded and shown since the page loaded. */
  framesShown = 0;
  private stamps: number[] = [];
  private bytes = 0;

  constructor(
    private readonly canvas: HTMLCanvasElement,
    private readonly status: HTMLElement,
    /** Shown over the canvas until the first frame: says why there is none. */
    private readonly placeholder: HTMLElement | null = null,
  ) {
    const ctx = canvas.getContext('2d');
    if (!ctx) throw new Error('2D canvas not available');
    this.ctx = ctx;
    this.showStatus('Camera idle');
  }

  /** Opens the stream (called when the panel becomes visible). */
  start(): void {
    if (this.socket) return;
    this.socket = new ReconnectingSocket({
      url: () => wsUrl('/camera'),
      binary: true,
      staleMs: 5000,
      onMessage: (d) => {
        if (typeof d === 'string') return; // control/text messages are ignored
        this.pending = d;
        void this.pump();
      },
      onState: (s) => this.onState(s),
    });
  }

  /** Reconnects now if the stream is waiting to retry (after a sign-in). */
  retryNow(): void {
    this.socket?.reconnectNow();
  }

  /** Closes the stream (panel off-screen or page hidden: no bandwidth for frames nobody
   * sees). */
  stop(): void {
    this.socket?.close();
    this.socket = null;
    this.showStatus('Paused while off-screen');
  }

  private onState(s: SocketState): void {
    if (s.kind === 'open') this.showStatus('Connected, waiting for frames…');
    else if (s.kind === 'waiting') this.showStatus(`Camera stream unavailable — retrying (attempt ${s.attempt})`);
    else this.showStatus('Connecting to the camera…');
  }

  private showStatus(text: string): void {
    this.status.textContent = text;
    if (this.placeholder) this.placeholder.textContent = text;
  }

  private async pump(): Promise<void> {
    if (this.decoding) return;
    this.decoding = true;
    try {
      while (this.pending) {
        const buf = this.pending;
        this.pending = null;
        let bmp: ImageBitmap;
        try {
          bmp = await createImageBitmap(new Blob([buf], { type: 'image/jpeg' }));
        } catch {
          continue; // a corrupt frame is skipped
        }
        if (this.canvas.width !== bmp.width || this.canvas.height !== bmp.height) {
          this.canvas.width = bmp.width;
          this.canvas.height = bmp.height;
        }
        this.ctx.drawImage(bmp, 0, 0);
        bmp.close();
        this.framesShown++;
        this.bytes += buf.byteLength;
        const now = performance.now();
        this.stamps.push(now);
        while (this.stamps.length > 0 && now - (this.stamps[0] as number) > 2000) this.stamps.shift();
        const fps = this.stamps.length > 1 ? ((this.stamps.length - 1) * 1000) / (now - (this.stamps[0] as number)) : 0;
        this.showStatus(
          `${this.canvas.width}×${this.canvas.height} · ${fps.toFixed(1)} fps · ${(buf.byteLength / 1024).toFixed(0)} KiB/frame`,
        );
        this.canvas.dataset.frames = String(this.framesShown);
      }
    } finally {
      this.decoding = false;
    }
  }
}
