/**
 * The page: connects to the FBA stream, decodes every packet, poses the avatar of `/avatar.json`
 * and renders it, with an overlay of rates, losses and latency. It reconnects when the server goes
 * away, refetches the avatar on every connection, and reports every problem in its status line:
 * nothing from the network is evaluated or inserted as HTML (text only), and no handler lets an
 * exception escape (an unexpected one is counted in `state().internalErrors` and shown).
 *
 * `window.retarget` is its API for tests and tools: `state()`, `recent()`, `highlight()`,
 * `project()`, `showOverlay()`, `timings()`. Page options (the query string): `camera=NAME` (a camera
 * of the avatar), `scale=S` (render resolution relative to the window, 0.25-2; default: 1,
 * lowered towards 0.5 while frames cost more than a 25 fps stream allows), `overlay=0`, `bench=1`
 * (render every animation frame, wait for the GPU, keep the timings).
 * @module app
 */

import * as THREE from "three";

import { AvatarError, validateAvatar } from "./avatar.js";
import { VERSION, codecTables } from "./codec.js";
import { forwardKinematics } from "./kinematics.js";
import { LatencyMeter, RateMeter, quantile } from "./meters.js";
import { PoseState } from "./pose.js";
import { StreamReceiver, droppedTotal } from "./receiver.js";
import { AvatarView } from "./scene.js";

const RECONNECT_S = [0.5, 1, 2, 4];
const AVATAR_RETRY_S = 5;
const STALL_S = 2;
const DROP_NOTICE_S = 5;
const RECENT_FRAMES = 1000;
const PENDING_FRAMES = 256;
const TIMINGS_KEPT = 5000;
const OVERLAY_EVERY_MS = 250;
/** Auto scale: a frame may cost this much [ms] (25 fps, less the decoding) ... */
const AUTO_BUDGET_MS = 36;
/** ... measured (waiting for the GPU) on every this many renders, the median of this many. */
const AUTO_EVERY = 8;
const AUTO_SAMPLES = 5;
const AUTO_MIN_SCALE = 0.5;

const nowS = () => performance.now() / 1e3;

/** The browser client. */
export class RetargetApp {
  /**
   * @param {object} options what the page is made of.
   * @param {object} options.tables the parsed BAP/FAP tables.
   * @param {HTMLCanvasElement} options.canvas where to render.
   * @param {HTMLElement} options.status the status line.
   * @param {HTMLElement} options.stats the rates line.
   * @param {HTMLElement} options.overlay the box holding both.
   * @param {string} options.streamUrl the ws:// URL of the stream.
   * @param {string} options.avatarUrl the URL of the avatar document.
   * @param {URLSearchParams} options.params page options: `camera`, `bench=1`, `overlay=0`.
   */
  constructor({ tables, canvas, status, stats, overlay, streamUrl, avatarUrl, params }) {
    this.codec = codecTables(tables);
    this.codecInfo = { packetFormat: VERSION, numBaps: tables.baps.length, numFaps: tables.faps.length };
    this.receiver = new StreamReceiver(this.codec);
    this.elements = { canvas, status, stats, overlay };
    this.streamUrl = streamUrl;
    this.avatarUrl = avatarUrl;
    this.cameraName = params.get("camera") ?? undefined;
    this.bench = params.get("bench") === "1";
    // render resolution / window size: given, or "auto" (the default): from 1 down to 0.5 while
    // a frame costs more than a 25 fps stream allows (a software renderer such as SwiftShader)
    const scale = Number(params.get("scale"));
    this.autoScale = !(Number.isFinite(scale) && scale >= 0.25 && scale <= 2);
    this.renderScale = this.autoScale ? 1 : scale;
    this.autoSamples = [];
    if (params.get("overlay") === "0") overlay.hidden = true;
    this.renderer = null;
    this.rendererError = null;
    this.avatarText = null;
    this.avatar = null;
    this.avatarError = null;
    this.avatarLoading = false;
    this.avatarRetryAt = 0;
    this.view = null;
    this.pose = null;
    this.pending = [];
    this.recentFrames = [];
    this.socket = null;
    this.connection = "connecting";
    this.closeInfo = "";
    this.attempt = 0;
    this.reconnectAt = null;
    this.reconnects = 0;
    this.lastFrame = null;
    this.lastFrameAt = null;
    this.lastDropAt = null;
    this.droppedSeen = 0;
    this.mismatch = null;
    this.frameRate = new RateMeter(2);
    this.byteRate = new RateMeter(2);
    this.renderRate = new RateMeter(2);
    this.latency = new LatencyMeter(10);
    this.streamId = null;
    this.dirty = true;
    this.rendered = 0;
    this.internalErrors = 0;
    this.lastInternalError = null;
    this.decodeMs = [];
    this.renderMs = [];
    this.overlayAt = 0;
    this.fbaStream = { state: "connecting", packets: 0, intra: 0, bytes: 0, first: null };
  }

  /** Start: the renderer, the avatar, the stream and the frame loop. */
  start() {
    this.guard(() => {
      this.renderer = new THREE.WebGLRenderer({ canvas: this.elements.canvas, antialias: false, powerPreference: "high-performance" });
      this.renderer.outputColorSpace = THREE.LinearSRGBColorSpace; // MuJoCo's colours are not gamma-encoded
      this.resize();
    }, (err) => {
      this.rendererError = `WebGL is not available: ${err.message}`;
    });
    window.addEventListener("resize", () => this.guard(() => this.resize()));
    this.loadAvatar();
    this.connect();
    const loop = () => {
      this.guard(() => this.tick());
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  /** Run `fn`; an exception is counted and shown, never thrown on. */
  guard(fn, onError) {
    try {
      fn();
    } catch (err) {
      if (onError) {
        onError(err);
        return;
      }
      this.internalErrors += 1;
      this.lastInternalError = `${err?.name ?? "Error"}: ${err?.message ?? err}`;
      console.warn("retarget page: internal error", err);
    }
  }

  resize() {
    if (this.renderer === null) return;
    const width = Math.max(1, window.innerWidth);
    const height = Math.max(1, window.innerHeight);
    this.renderer.setPixelRatio((window.devicePixelRatio || 1) * this.renderScale);
    this.renderer.setSize(width, height, false);
    if (this.view !== null) {
      this.view.camera.aspect = width / height;
      this.view.camera.updateProjectionMatrix();
    }
    this.dirty = true;
  }

  // ------------------------------------------------------------ the avatar

  /** Fetch and check `/avatar.json`; rebuild the scene when it changed. */
  async loadAvatar() {
    if (this.avatarLoading) return;
    this.avatarLoading = true;
    try {
      const response = await fetch(this.avatarUrl, { cache: "no-store" });
      const text = await response.text();
      if (!response.ok) throw new AvatarError(`${this.avatarUrl} answered ${response.status}: ${text.slice(0, 200)}`);
      if (text !== this.avatarText) this.useAvatar(text);
      this.avatarError = null;
    } catch (err) {
      this.avatarError = err instanceof AvatarError ? err.message : `cannot load ${this.avatarUrl}: ${err.message}`;
      this.avatarRetryAt = nowS() + AVATAR_RETRY_S;
    } finally {
      this.avatarLoading = false;
      this.dirty = true;
    }
  }

  useAvatar(text) {
    let doc;
    try {
      doc = JSON.parse(text);
    } catch (err) {
      throw new AvatarError(`avatar.json is not JSON: ${err.message}`);
    }
    const avatar = validateAvatar(doc, this.codecInfo);
    const view = new AvatarView(avatar, { camera: this.cameraName });
    if (this.view !== null) this.view.dispose();
    this.avatar = avatar;
    this.avatarText = text;
    this.view = view;
    this.pose = new PoseState(avatar);
    this.mismatch = null;
    for (const frame of this.pending) this.applyFrame(frame);
    this.pending = [];
    this.resize();
  }

  // ------------------------------------------------------------ the stream

  connect() {
    this.reconnectAt = null;
    this.connection = "connecting";
    this.fbaStream.state = "connecting";
    let socket;
    try {
      socket = new WebSocket(this.streamUrl);
    } catch (err) {
      this.closeInfo = err.message;
      this.scheduleReconnect();
      return;
    }
    socket.binaryType = "arraybuffer";
    this.socket = socket;
    socket.onopen = () => this.guard(() => {
      this.connection = "open";
      this.fbaStream.state = "open";
      this.attempt = 0;
    });
    socket.onmessage = (event) => this.guard(() => this.onPacket(event.data));
    socket.onclose = (event) => this.guard(() => {
      if (this.socket !== socket) return;
      this.socket = null;
      this.fbaStream.state = `closed ${event.code}`;
      this.closeInfo = `code ${event.code}${event.reason ? `, ${event.reason}` : ""}`;
      this.scheduleReconnect();
    });
  }

  scheduleReconnect() {
    this.connection = "closed";
    const delay = RECONNECT_S[Math.min(this.attempt, RECONNECT_S.length - 1)];
    this.attempt += 1;
    this.reconnectAt = nowS() + delay;
  }

  onPacket(data) {
    const t0 = performance.now();
    if (!(data instanceof ArrayBuffer)) return; // text messages are not part of the stream
    const bytes = new Uint8Array(data);
    const stream = this.fbaStream;
    if (bytes.length) {
      if (stream.first === null) stream.first = bytes[0] & 1 ? "intra" : "predictive";
      stream.intra += bytes[0] & 1;
    }
    stream.packets += 1;
    stream.bytes += bytes.length;
    const now = nowS();
    this.byteRate.add(now, bytes.length);
    const frames = this.receiver.receive(bytes, now);
    this.takeFrames(frames, now);
    if (this.bench) this.keep(this.decodeMs, performance.now() - t0);
  }

  takeFrames(frames, now) {
    for (const frame of frames) {
      if (frame.streamId !== this.streamId) {
        this.streamId = frame.streamId;
        this.latency.reset();
      }
      this.latency.add(now * 1e3, frame.timestampMs);
      this.frameRate.add(now);
      this.lastFrame = frame;
      this.lastFrameAt = now;
      if (this.pose === null) {
        this.pending.push(frame);
        if (this.pending.length > PENDING_FRAMES) this.pending.shift();
      } else {
        this.applyFrame(frame);
      }
    }
    const dropped = droppedTotal(this.receiver.stats);
    if (dropped !== this.droppedSeen) {
      this.droppedSeen = dropped;
      this.lastDropAt = now;
    }
  }

  applyFrame(frame) {
    this.pose.apply(frame);
    if (frame.intra || this.mismatch === null) {
      const { sent, used } = this.pose.coverage(frame);
      this.mismatch = sent > 0 && used === 0 ? sent : 0;
    }
    this.recentFrames.push({ seq: frame.seq, streamId: frame.streamId, timestampMs: frame.timestampMs, qpos: Array.from(this.pose.shown()) });
    if (this.recentFrames.length > RECENT_FRAMES) this.recentFrames.shift();
    this.dirty = true;
  }

  // ------------------------------------------------------------ the frame loop

  tick() {
    const now = nowS();
    this.takeFrames(this.receiver.poll(now), now);
    if (this.reconnectAt !== null && now >= this.reconnectAt) {
      this.reconnects += 1;
      this.loadAvatar(); // the server may have changed
      this.connect();
    }
    if (this.avatarError !== null && now >= this.avatarRetryAt && !this.avatarLoading) this.loadAvatar();
    if (this.renderer !== null && this.view !== null && (this.dirty || this.bench)) {
      const t0 = performance.now();
      this.view.update(forwardKinematics(this.avatar, this.pose.shown()));
      this.renderer.render(this.view.scene, this.view.camera);
      const measure = this.bench || (this.autoScale && this.rendered % AUTO_EVERY === 0);
      if (measure) {
        const gl = this.renderer.getContext();
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4)); // wait for the GPU
        const ms = performance.now() - t0;
        if (this.bench) this.keep(this.renderMs, ms);
        if (this.autoScale) this.adaptScale(ms);
      }
      this.renderRate.add(now);
      this.rendered += 1;
      this.dirty = false;
    }
    if (performance.now() - this.overlayAt >= OVERLAY_EVERY_MS) {
      this.overlayAt = performance.now();
      this.showOverlayText(now);
    }
  }

  /** Auto scale: lower the render resolution while the median measured frame is over budget. */
  adaptScale(ms) {
    this.autoSamples.push(ms);
    if (this.autoSamples.length < AUTO_SAMPLES) return;
    const median = quantile(this.autoSamples, 0.5);
    this.autoSamples = [];
    if (median > AUTO_BUDGET_MS && this.renderScale > AUTO_MIN_SCALE) {
      this.renderScale = Math.max(AUTO_MIN_SCALE, this.renderScale * Math.SQRT1_2);
      this.resize();
    }
  }

  keep(list, value) {
    list.push(value);
    if (list.length > TIMINGS_KEPT) list.shift();
  }

  // ------------------------------------------------------------ what the user sees

  /** @returns {{level: string, text: string}} the most important thing to say now. */
  status(now = nowS()) {
    if (this.internalErrors) return { level: "error", text: `internal error (${this.internalErrors}): ${this.lastInternalError}` };
    if (this.rendererError !== null) return { level: "error", text: this.rendererError };
    if (this.avatarError !== null) return { level: "error", text: `avatar: ${this.avatarError}` };
    if (this.mismatch) {
      return {
        level: "error",
        text: `avatar.json does not match the stream: none of its ${this.mismatch} parameters drive a joint of avatar "${this.avatar.name}"`,
      };
    }
    if (this.connection === "closed") {
      const wait = Math.max(0, this.reconnectAt - now).toFixed(1);
      return { level: "warn", text: `disconnected from ${this.streamUrl} (${this.closeInfo}); reconnecting in ${wait} s` };
    }
    if (this.connection === "connecting") return { level: "warn", text: `connecting to ${this.streamUrl}` };
    if (this.lastDropAt !== null && now - this.lastDropAt < DROP_NOTICE_S) {
      const reasons = Object.entries(this.receiver.stats.dropped).filter(([, n]) => n).map(([reason, n]) => `${reason} ${n}`);
      return { level: "warn", text: `dropping bad packets: ${reasons.join(", ")}` };
    }
    if (this.lastFrameAt === null) return { level: "warn", text: "connected; waiting for the first frame" };
    if (now - this.lastFrameAt > STALL_S) return { level: "warn", text: `connected; no frame for ${(now - this.lastFrameAt).toFixed(0)} s` };
    if (this.avatar === null) return { level: "warn", text: "live; loading the avatar" };
    return { level: "ok", text: `live: avatar "${this.avatar.name}"` };
  }

  showOverlayText(now) {
    const { status, stats } = this.elements;
    const s = this.status(now);
    status.textContent = s.text;
    status.className = s.level;
    const st = this.receiver.stats;
    const latency = this.latency.summary();
    const ms = (v) => (Number.isFinite(v) ? v.toFixed(0) : "-");
    stats.textContent =
      `${this.frameRate.rate(now).toFixed(1)} fps · ${((this.byteRate.sizeRate(now) * 8) / 1e3).toFixed(2)} kbit/s · ` +
      `lost ${st.lost} · dropped ${droppedTotal(st)} · latency ${ms(latency.median)} ms (p90 ${ms(latency.p90)}) · ` +
      `render ${this.renderRate.rate(now).toFixed(0)} fps` +
      (this.renderScale === 1 ? "" : ` at ${(100 * this.renderScale).toFixed(0)} % resolution`);
  }

  /** @returns {object} what the page knows now (see the module docstring). */
  state() {
    const now = nowS();
    const shown = this.pose === null ? null : this.pose.shown();
    const qpos = {};
    if (shown !== null) for (const joint of this.avatar.joints) qpos[joint.name] = shown[joint.qpos];
    const st = this.receiver.stats;
    const frame = this.lastFrame;
    return {
      status: this.status(now),
      connection: this.connection,
      reconnects: this.reconnects,
      avatar: this.avatar === null ? null : { name: this.avatar.name, bodies: this.avatar.bodies.length, geoms: this.view.drawn, skipped: this.view.skipped },
      frame: frame === null ? null : { seq: frame.seq, streamId: frame.streamId, timestampMs: frame.timestampMs, intra: frame.intra },
      qpos,
      stats: { ...st, dropped: { ...st.dropped }, droppedTotal: droppedTotal(st) },
      fps: this.frameRate.rate(now),
      kbps: (this.byteRate.sizeRate(now) * 8) / 1e3,
      latencyMs: this.latency.summary(),
      rendered: this.rendered,
      renderScale: this.renderScale,
      internalErrors: this.internalErrors,
      overlay: { status: this.elements.status.textContent, stats: this.elements.stats.textContent },
    };
  }

  /** @returns {object[]} the last frames' shown poses: {seq, streamId, timestampMs, qpos (nq)}. */
  recent() {
    return this.recentFrames.slice();
  }

  /** @returns {object} decode and render times [ms] and their median and p90 (bench mode). */
  timings() {
    const summary = (v) => ({ n: v.length, median: quantile(v, 0.5), p90: quantile(v, 0.9) });
    return { decodeMs: this.decodeMs.slice(), renderMs: this.renderMs.slice(), decode: summary(this.decodeMs), render: summary(this.renderMs) };
  }
}

/**
 * The page's API on `window.retarget` (plain data in and out).
 * @param {RetargetApp} app the page.
 * @returns {object} the functions.
 */
export function pageApi(app) {
  return Object.freeze({
    state: () => app.state(),
    recent: () => app.recent(),
    timings: () => app.timings(),
    highlight: (names, rgb) => {
      const found = app.view === null ? [] : app.view.highlight(names, rgb);
      app.dirty = true;
      return found;
    },
    project: (name) => (app.view === null ? null : app.view.project(name)),
    showOverlay: (on) => {
      app.elements.overlay.hidden = !on;
    },
  });
}
