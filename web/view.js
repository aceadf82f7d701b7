// One job's view: status, progress bar, convergence plot, frames with a slider, the
// final image (or, with the Mesh toggle, the final image with the solver's mesh drawn
// over it) and its downloads, and a cancel button. Follows the job's event stream
// (status, progress, frame), or polls it with If-None-Match when the stream fails.

import * as api from './api.js';
import { drawPlot } from './plot.js';

export const TERMINAL = new Set(['succeeded', 'failed', 'canceled']);
const POLL_MS = 1000;
const BLOB_CACHE = 48;

const fmtInt = new Intl.NumberFormat('en');

export function fmtUnshot(u) {
  if (!Number.isFinite(u)) return '–';
  if (u === 0) return '0';
  return u >= 0.001 ? u.toFixed(4) : u.toExponential(2);
}

export function fmtSeconds(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return '–';
  if (s < 1) return '<1 s';
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 5400) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
  return `${(s / 3600).toFixed(1)} h`;
}

function stem(output) {
  return (output || 'image').replace(/\.(png|ppm)$/i, '');
}

/** Unshot fraction against shots, per job, from whatever the page hears. */
export class History {
  constructor() {
    this.points = new Map();
    this.attempts = new Map();
  }

  /** A point; one older than the last (from a slower source) is dropped. */
  add(id, shots, unshot) {
    if (!Number.isFinite(shots) || !Number.isFinite(unshot)) return;
    let list = this.points.get(id);
    // Before the first shot all the emitted power is unshot: every curve starts at (0, 1).
    if (!list) this.points.set(id, (list = [[0, 1]]));
    const last = list[list.length - 1];
    if (last && shots < last[0]) return;
    if (last && shots === last[0]) {
      last[1] = unshot;
      return;
    }
    list.push([shots, unshot]);
  }

  addJob(job) {
    if (!job || !job.progress) return;
    // A requeued job starts its solve over: so does its curve.
    const attempts = this.attempts.get(job.id) || 0;
    if (job.attempts > attempts) {
      if (attempts > 0) this.points.delete(job.id);
      this.attempts.set(job.id, job.attempts);
    }
    if (job.status === 'queued') this.add(job.id, 0, 1);
    else this.add(job.id, job.progress.shots, job.progress.unshot_fraction);
  }

  get(id) {
    return this.points.get(id) || [];
  }
}

export class JobView {
  constructor(root, { slot, history, onActivate, onChange, toast }) {
    this.root = root;
    this.slot = slot;
    this.history = history;
    this.onChange = onChange || (() => {});
    this.toast = toast || (() => {});
    root.appendChild(document.getElementById('view-template').content.cloneNode(true));
    this.$ = {};
    root.querySelectorAll('[data-role]').forEach((node) => {
      this.$[node.dataset.role] = node;
    });
    this.$.slot.textContent = slot;
    root.addEventListener('pointerdown', () => onActivate && onActivate(this));
    root.addEventListener('focusin', () => onActivate && onActivate(this));

    this.job = null;
    this.frames = []; // shots of the stored frames, ascending
    this.follow = true;
    this.position = null; // what the image shows: {shot} or {final: true}
    this.showMesh = false; // the final image with the solver's mesh over it (mesh.png)
    this.blobs = new Map(); // key -> object URL, oldest first
    this.wanted = null;
    this.loading = false;
    this.watcher = null;
    this.pollTimer = null;
    this.etag = null;
    this.transport = '';

    this.$.slider.addEventListener('input', () => {
      const positions = this.positions();
      const k = Number(this.$.slider.value);
      this.follow = k >= positions.length - 1;
      this.want(positions[k]);
      this.renderFrames();
    });
    this.$.live.addEventListener('click', () => {
      this.follow = true;
      const positions = this.positions();
      if (positions.length) this.want(positions[positions.length - 1]);
      this.renderFrames();
    });
    this.$.cancel.addEventListener('click', () => this.cancel());
    this.$.mesh.addEventListener('click', () => this.toggleMesh());
    for (const role of ['dl-png', 'dl-ppm', 'dl-patches', 'dl-mesh']) {
      this.$[role].addEventListener('click', (e) => this.download(e, this.$[role]));
    }
    new ResizeObserver(() => this.renderPlot()).observe(this.$.plot);
    this.render();
  }

  get id() {
    return this.job ? this.job.id : null;
  }

  /** Shows a job (a job object from the API). */
  show(job) {
    if (this.job && job && this.job.id === job.id) {
      this.update(job);
      return;
    }
    this.stop();
    for (const url of this.blobs.values()) URL.revokeObjectURL(url);
    this.blobs.clear();
    this.job = job;
    this.etag = null;
    this.follow = true;
    this.position = null;
    this.wanted = null;
    this.showMesh = false;
    this.frames = job ? job.frames.map((f) => f.shot) : [];
    this.$.image.hidden = true;
    this.$.image.removeAttribute('src');
    delete this.$.image.dataset.source;
    this.root.dataset.final = 'false';
    if (job) {
      this.history.addJob(job);
      if (!TERMINAL.has(job.status)) this.watch();
      this.showNewest();
    }
    this.render();
    this.onChange(this);
  }

  /** A newer copy of this view's job (from the queue, the stream or a poll). */
  update(job) {
    if (!this.job || !job || job.id !== this.job.id) return;
    // A job never leaves a terminal state: a copy that is not terminal is older than the
    // view's (the cancel request's reply, sent while the job still ran, can arrive after
    // the stream's end).
    if (TERMINAL.has(this.job.status) && !TERMINAL.has(job.status)) return;
    const was = this.job.status;
    // The stream's progress may be newer than a list poll's copy: keep the newest.
    if (job.progress.shots < this.job.progress.shots && job.status === this.job.status) {
      job = { ...job, progress: this.job.progress };
    }
    this.job = job;
    this.history.addJob(job);
    const before = this.frames[this.frames.length - 1];
    this.frames = job.frames.map((f) => f.shot);
    const after = this.frames[this.frames.length - 1];
    if (TERMINAL.has(job.status)) {
      this.stop();
      this.transport = '';
    }
    if (job.status === 'succeeded' && was !== 'succeeded') {
      this.follow = true; // done: show the final image, wherever the slider was
      this.showNewest();
    } else if (after !== before && this.follow) {
      this.showNewest();
    }
    this.render();
    if (was !== job.status) this.onChange(this);
  }

  positions() {
    const list = this.frames.map((shot) => ({ shot }));
    if (this.job && this.job.status === 'succeeded') list.push({ final: true });
    return list;
  }

  showNewest() {
    const positions = this.positions();
    if (this.follow && positions.length) this.want(positions[positions.length - 1]);
  }

  // ---- following the job -------------------------------------------------------

  watch() {
    const job = this.job;
    this.watcher = api.followEvents(job.links.events, {
      on: (name, data) => this.onEvent(job.id, name, data),
      onEnd: () => this.streamEnded(job.id),
      onFail: () => this.streamEnded(job.id),
    });
    this.transport = `live · ${this.watcher.kind}`;
    this.root.dataset.transport = this.watcher.kind;
  }

  onEvent(id, name, data) {
    if (!this.job || this.job.id !== id) return;
    if (name === 'status') {
      this.update(data);
    } else if (name === 'progress') {
      const { status, ...progress } = data;
      this.job = { ...this.job, status, progress };
      this.history.add(id, progress.shots, progress.unshot_fraction);
      this.renderProgress();
      this.renderPlot();
    } else if (name === 'frame') {
      if (!this.frames.includes(data.shot)) {
        this.frames.push(data.shot);
        this.frames.sort((a, b) => a - b);
      }
      if (this.follow) this.want({ shot: data.shot });
      this.renderFrames();
      this.renderDetails();
    }
  }

  streamEnded(id) {
    if (!this.job || this.job.id !== id) return;
    if (this.watcher) this.watcher.close();
    this.watcher = null;
    if (!TERMINAL.has(this.job.status)) this.startPolling();
  }

  startPolling() {
    if (this.pollTimer) return;
    this.transport = 'polling · 1 s';
    this.root.dataset.transport = 'polling';
    this.renderTransport();
    const id = this.job.id;
    const tick = async () => {
      if (!this.job || this.job.id !== id) return;
      try {
        const { job, etag } = await api.pollJob(id, this.etag);
        this.etag = etag;
        if (job) this.update(job);
      } catch (e) {
        if (e.status === 404) {
          this.stop();
          this.toast(`Job ${id.slice(0, 8)} no longer exists.`, 'error');
          return;
        }
      }
      if (this.job && this.job.id === id && !TERMINAL.has(this.job.status)) {
        this.pollTimer = setTimeout(tick, document.hidden ? 5 * POLL_MS : POLL_MS);
      } else {
        this.pollTimer = null;
      }
    };
    this.pollTimer = setTimeout(tick, 0);
  }

  stop() {
    if (this.watcher) this.watcher.close();
    this.watcher = null;
    if (this.pollTimer) clearTimeout(this.pollTimer);
    this.pollTimer = null;
  }

  async cancel() {
    if (!this.job) return;
    this.$.cancel.disabled = true;
    try {
      this.update(await api.cancelJob(this.job.id));
    } catch (e) {
      this.toast(`Cancel failed: ${e.message}`, 'error');
    } finally {
      this.$.cancel.disabled = false;
      this.render();
    }
  }

  // ---- images ------------------------------------------------------------------

  /** Shows the final image with the solver's mesh over it, or without. */
  toggleMesh() {
    this.showMesh = !this.showMesh;
    // The overlay is of the final image: turning it on goes there.
    if (this.showMesh) this.follow = true;
    if (this.showMesh || (this.position && this.position.final)) this.want({ final: true });
    this.renderFrames();
  }

  /** Shows a frame or the final image, fetching it (with the token) if need be. */
  want(position) {
    if (!position) return;
    this.wanted = position;
    this.pump();
  }

  async pump() {
    if (this.loading) return;
    this.loading = true;
    try {
      while (this.wanted && this.job) {
        const position = this.wanted;
        this.wanted = null;
        const mesh = Boolean(position.final && this.showMesh);
        const key = mesh ? 'mesh' : position.final ? 'final' : `frame-${position.shot}`;
        const links = this.job.links;
        const path = mesh ? links.mesh_png : position.final ? links.image_png : `${links.self}/frames/${position.shot}.png`;
        if (!path) continue;
        const id = this.job.id;
        let url = this.blobs.get(key);
        if (!url) {
          let blob;
          try {
            blob = await api.getBlob(path);
          } catch (e) {
            if (e.status === 404 && !position.final) {
              // Thinned out by the server: forget it.
              this.frames = this.frames.filter((s) => s !== position.shot);
              this.renderFrames();
            } else if (mesh && this.job && this.job.id === id) {
              // No overlay for this job: show the image.
              this.showMesh = false;
              this.toast('This job has no mesh overlay.', 'error');
              this.wanted = this.wanted || position;
              this.renderFrames();
            }
            continue;
          }
          if (!this.job || this.job.id !== id) break;
          url = URL.createObjectURL(blob);
          this.blobs.set(key, url);
          while (this.blobs.size > BLOB_CACHE) {
            const [oldKey, oldUrl] = this.blobs.entries().next().value;
            if (oldKey === key) break;
            URL.revokeObjectURL(oldUrl);
            this.blobs.delete(oldKey);
          }
        }
        const next = new Image();
        next.src = url;
        try {
          await next.decode();
        } catch {
          continue;
        }
        if (!this.job || this.job.id !== id) continue;
        this.$.image.src = url;
        this.$.image.dataset.source = path;
        this.$.image.hidden = false;
        this.position = { ...position, mesh };
        this.root.dataset.final = position.final ? 'true' : 'false';
        this.root.dataset.mesh = mesh ? 'true' : 'false';
        this.renderFrames();
        this.renderPlaceholder();
      }
    } finally {
      this.loading = false;
    }
  }

  async download(event, anchor) {
    if (anchor.getAttribute('aria-disabled') === 'true') {
      event.preventDefault();
      return;
    }
    if (!api.getToken()) return; // a plain link does it
    // With a token the browser cannot fetch the link itself: fetch it, then save the blob.
    event.preventDefault();
    try {
      const blob = await api.getBlob(anchor.dataset.href);
      const url = URL.createObjectURL(blob);
      const a = document.createElement('a');
      a.href = url;
      a.download = anchor.getAttribute('download') || '';
      document.body.appendChild(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(url), 10_000);
    } catch (e) {
      this.toast(`Download failed: ${e.message}`, 'error');
    }
  }

  // ---- rendering -----------------------------------------------------------------

  render() {
    const job = this.job;
    this.root.dataset.status = job ? job.status : 'empty';
    this.root.dataset.jobId = job ? job.id : '';
    this.$.title.textContent = job ? job.scene.output : 'No job';
    this.$.id.textContent = job ? job.id.slice(0, 8) : '';
    this.$.id.title = job ? job.id : '';
    const chip = this.$.status;
    chip.hidden = !job;
    if (job) {
      chip.textContent = job.cancel_requested && job.status === 'running' ? 'canceling' : job.status;
      chip.dataset.status = job.status;
    }
    const active = job && !TERMINAL.has(job.status);
    this.$.cancel.hidden = !active;
    this.$.cancel.disabled = Boolean(job && job.cancel_requested);
    this.renderMeta();
    this.renderProgress();
    this.renderFrames();
    this.renderPlot();
    this.renderDownloads();
    this.renderPlaceholder();
    this.renderTransport();
    this.renderDetails();
    const err = this.$.error;
    err.hidden = !(job && job.error);
    if (job && job.error) err.textContent = `${job.error.code}: ${job.error.message}`;
  }

  renderMeta() {
    const job = this.job;
    if (!job) {
      this.$.meta.textContent = '';
      return;
    }
    const s = job.scene;
    const parts = [
      `${fmtInt.format(s.surfaces)} surfaces`,
      `${fmtInt.format(s.patches)} patches`,
      `${s.width}×${s.height}`,
      `threshold ${s.threshold}`,
    ];
    if (job.started_at) {
      const end = job.finished_at ? Date.parse(job.finished_at) : Date.now();
      parts.push(`${job.finished_at ? 'took' : 'running'} ${fmtSeconds((end - Date.parse(job.started_at)) / 1000)}`);
    }
    this.$.meta.textContent = parts.join(' · ');
    this.$.stage.style.aspectRatio = `${s.width} / ${s.height}`;
  }

  renderDetails() {
    const job = this.job;
    const dl = this.$.details;
    dl.hidden = !job;
    if (!job) return;
    const time = (iso) => (iso ? new Date(iso).toLocaleTimeString() : '–');
    const between = (a, b) => (a && b ? fmtSeconds((Date.parse(b) - Date.parse(a)) / 1000) : '–');
    const rows = [
      ['job', job.id],
      ['submitted', time(job.created_at)],
      ['waited', job.started_at ? between(job.created_at, job.started_at) : job.status === 'queued' ? 'waiting' : '–'],
      ['solved in', job.finished_at ? between(job.started_at, job.finished_at) : '–'],
      ['frames', `${fmtInt.format(this.frames.length)} kept`],
    ];
    if (job.attempts > 1) rows.push(['attempts', String(job.attempts)]);
    dl.replaceChildren(
      ...rows.flatMap(([k, v]) => {
        const dt = document.createElement('dt');
        dt.textContent = k;
        const dd = document.createElement('dd');
        dd.textContent = v;
        dd.title = v;
        if (k === 'job') dd.className = 'mono';
        return [dt, dd];
      }),
    );
  }

  renderProgress() {
    const job = this.job;
    const p = job ? job.progress : null;
    const fraction = p ? Math.max(0, Math.min(1, p.fraction)) : 0;
    const pct = Math.round(fraction * 1000) / 10;
    this.$.fill.style.width = `${fraction * 100}%`;
    this.$.bar.setAttribute('aria-valuenow', String(pct));
    this.$.bar.dataset.status = job ? job.status : '';
    if (!p) {
      for (const k of ['shots', 'unshot', 'pct', 'eta']) this.$[k].textContent = '–';
      return;
    }
    this.$.shots.textContent = fmtInt.format(p.shots);
    this.$.shots.title = p.max_shots ? `at most ${fmtInt.format(p.max_shots)}` : '';
    this.$.unshot.textContent = `${fmtUnshot(p.unshot_fraction)} → ${job.scene.threshold}`;
    this.$.pct.textContent = `${pct.toFixed(pct < 100 ? 1 : 0)} %`;
    this.$.eta.textContent = job.status === 'running' ? fmtSeconds(p.eta_s) : job.status === 'queued' ? 'queued' : '–';
  }

  renderFrames() {
    const positions = this.positions();
    const box = this.$.frames;
    box.hidden = positions.length < 2;
    const slider = this.$.slider;
    slider.max = String(Math.max(0, positions.length - 1));
    let k = positions.length - 1;
    if (this.position) {
      const found = positions.findIndex((p) => (this.position.final ? p.final : p.shot === this.position.shot));
      if (found >= 0) k = found;
    }
    if (!this.follow && this.wanted) {
      const w = positions.findIndex((p) => (this.wanted.final ? p.final : p.shot === this.wanted.shot));
      if (w >= 0) k = w;
    }
    slider.value = String(Math.max(0, k));
    const nFrames = this.frames.length;
    const pos = positions[k];
    this.$['frame-label'].textContent = !pos
      ? ''
      : pos.final
        ? `final (${nFrames} frame${nFrames === 1 ? '' : 's'} before)`
        : `shot ${fmtInt.format(pos.shot)} · ${k + 1}/${nFrames}`;
    this.$.live.classList.toggle('on', this.follow);
    this.$.live.setAttribute('aria-pressed', String(this.follow));
    const caption = this.$.caption;
    const shown = this.position;
    caption.hidden = !shown || this.$.image.hidden;
    if (shown) {
      caption.textContent = shown.final
        ? `final · ${fmtInt.format(this.job ? this.job.progress.shots : 0)} shots${shown.mesh ? ' · mesh' : ''}`
        : `frame · shot ${fmtInt.format(shown.shot)}`;
      caption.dataset.kind = shown.final ? 'final' : 'frame';
    }
    const toggle = this.$.mesh;
    toggle.hidden = !(this.job && this.job.status === 'succeeded' && this.job.links.mesh_png);
    toggle.setAttribute('aria-pressed', String(this.showMesh));
  }

  renderPlaceholder() {
    const job = this.job;
    const ph = this.$.placeholder;
    const hasImage = !this.$.image.hidden;
    ph.hidden = hasImage;
    if (hasImage) return;
    ph.replaceChildren();
    const line = (text, cls) => {
      const p = document.createElement('span');
      p.textContent = text;
      if (cls) p.className = cls;
      ph.appendChild(p);
    };
    if (!job) return line('Submit a script, or pick a job from the queue.');
    switch (job.status) {
      case 'queued':
        return line('Queued: waiting for a worker…');
      case 'running':
        line(this.frames.length ? 'Loading frame…' : 'Solving…');
        if (!this.frames.length) {
          line('No intermediate frames yet: `iteration N` on gn_camera asks for one every N shots.', 'hint');
        }
        return undefined;
      case 'succeeded':
        return line('Loading the image…');
      case 'canceled':
        return line('Canceled before it finished.');
      default:
        return line('The job failed.');
    }
  }

  renderDownloads() {
    const job = this.job;
    const links = job ? job.links : {};
    const name = stem(job && job.scene.output);
    const set = (role, href, file) => {
      const a = this.$[role];
      if (href) {
        a.href = href;
        a.dataset.href = href;
        a.setAttribute('download', file);
        a.setAttribute('aria-disabled', 'false');
      } else {
        a.removeAttribute('href');
        delete a.dataset.href;
        a.setAttribute('aria-disabled', 'true');
      }
    };
    set('dl-png', links.image_png, `${name}.png`);
    set('dl-ppm', links.image_ppm, `${name}.ppm`);
    set('dl-patches', links.patches, `${name}.patches.json`);
    set('dl-mesh', links.mesh_png, `${name}.mesh.png`);
  }

  renderPlot() {
    const job = this.job;
    const points = job ? this.history.get(job.id) : [];
    drawPlot(this.$.plot, points, job ? job.scene.threshold : 0.01);
    const note = this.$['plot-note'];
    if (job && points.length <= 2 && TERMINAL.has(job.status)) note.textContent = 'ran before this page saw it';
    else note.textContent = job ? `${fmtInt.format(points.length)} points` : '';
  }

  renderTransport() {
    this.$.transport.textContent = this.job && !TERMINAL.has(this.job.status) ? this.transport : '';
  }
}
