// EgoCap Workbench viewer: the page behind `egocap view` (viewer/server.h).
// Every view has a URL: /, /session/S, /session/S/sequence/Q/frame/N. The
// server sends overlay geometry in OpenCV pixels of the full-resolution image
// (centre of the top-left pixel at (0, 0)); this page only scales and draws it.
'use strict';

const COLOURS = {
  detections: '#ffeb3b',   // detected board corners
  board: '#ff00ff',        // board reprojected from the solved rig pose
  visible: '#00e5ff',      // label, visibility 2
  occluded: '#ff9100',     // label, visibility 1
  skeleton: 'rgba(255,255,255,0.85)',
  circle: '#ff4081',       // the lens's measured image circle
  fov: '#b388ff',          // the edge of the model's valid field of view
};
const overlays = { detections: true, board: true, labels: true, skeleton: true, circle: true };
const state = { token: 0, frame: null, summary: null, summaryKey: '', views: [], ready: false };
window.egocapViewer = state;  // read by the browser test

const main = document.getElementById('main');
const crumbs = document.getElementById('crumbs');
const toggles = document.getElementById('toggles');

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

async function getJson(url, options) {
  const r = await fetch(url, options);
  const text = await r.text();
  if (!r.ok) throw new Error(text.trim() || `${r.status} ${url}`);
  return JSON.parse(text);
}

function frameUrl(session, sequence, index) {
  return `/session/${encodeURIComponent(session)}/sequence/${encodeURIComponent(sequence)}/frame/${index}`;
}

function setCrumbs(parts) {
  crumbs.replaceChildren(el('a', { href: '/', text: 'EgoCap Workbench' }));
  for (const [text, href] of parts) {
    crumbs.append(el('span', { class: 'sep', text: '›' }));
    crumbs.append(href ? el('a', { href, text }) : el('span', { text }));
  }
}

function showError(err) {
  main.replaceChildren(el('p', { class: 'error', text: String(err.message || err) }));
}

// --- sessions ------------------------------------------------------------------
function rigPills(rig) {
  const span = el('span');
  for (const k of ['ok', 'single_view', 'interpolated', 'missing', 'none'])
    if (rig[k]) span.append(el('span', { class: `pill ${k}`, text: `${k.replace('_', ' ')} ${rig[k]}` }));
  return span;
}

async function renderSessions(only) {
  toggles.hidden = true;
  setCrumbs(only ? [[only, null]] : []);
  const sessions = await getJson('/api/sessions');
  const shown = only ? sessions.filter((s) => s.name === only) : sessions;
  const out = [];
  if (!shown.length) out.push(el('p', { class: 'muted', text: 'The store has no sessions (run `egocap ingest`).' }));
  for (const s of shown) {
    out.push(el('h2', {}, el('a', { href: `/session/${encodeURIComponent(s.name)}`, text: s.name })));
    out.push(el('p', { class: 'muted', text: `${s.root} · ${s.static_cameras} static and ${s.fisheye_cameras} fisheye cameras · subjects: ${s.subjects.map((x) => `${x.name} (${x.split})`).join(', ') || 'none'}` }));
    const table = el('table');
    table.append(el('tr', {}, ...['sequence', 'kind', 'frames', 'rig pose', 'labelled frames', 'samples', 'QC'].map((t) => el('th', { text: t }))));
    for (const q of s.sequences) {
      const first = 0;
      table.append(el('tr', {},
        el('td', {}, el('a', { href: frameUrl(s.name, q.sequence, first), text: q.sequence })),
        el('td', { text: q.kind }),
        el('td', { text: `${q.frames_in_store} / ${q.num_frames}` }),
        el('td', {}, rigPills(q.rig)),
        el('td', { text: String(q.labelled_frames) }),
        el('td', { text: String(q.samples) }),
        el('td', { text: q.qc.results ? `${q.qc.flagged} flagged of ${q.qc.results}` : 'not run' })));
    }
    out.push(table);
  }
  main.replaceChildren(...out);
}

// --- frame view ------------------------------------------------------------------
function loadImage(url) {
  return new Promise((resolve, reject) => {
    const img = new Image();
    img.onload = () => resolve(img);
    img.onerror = () => reject(new Error(`image ${url} did not load`));
    img.src = url;
  });
}

function dot(ctx, x, y, r, colour) {
  ctx.beginPath();
  ctx.arc(x, y, r, 0, 2 * Math.PI);
  ctx.fillStyle = colour;
  ctx.fill();
}

function drawStatic(view) {
  const { canvas, image, data } = view;
  const ctx = canvas.getContext('2d');
  ctx.drawImage(image, 0, 0, canvas.width, canvas.height);
  const s = canvas.width / (data.width || canvas.width);
  const px = (p) => [(p[0] + 0.5) * s, (p[1] + 0.5) * s];
  if (overlays.board && data.board.length) {
    ctx.strokeStyle = COLOURS.board;
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    for (const [a, b] of state.frame.board_edges) {
      const pa = data.board[a], pb = data.board[b];
      if (!pa || !pb) continue;
      ctx.moveTo(...px(pa));
      ctx.lineTo(...px(pb));
    }
    ctx.stroke();
    for (const p of data.board) if (p) dot(ctx, ...px(p), 1.5, COLOURS.board);
  }
  if (overlays.detections && view.corners) {
    ctx.strokeStyle = COLOURS.detections;
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    for (const p of view.corners) {
      const [x, y] = px(p);
      ctx.moveTo(x - 3, y - 3); ctx.lineTo(x + 3, y + 3);
      ctx.moveTo(x - 3, y + 3); ctx.lineTo(x + 3, y - 3);
    }
    ctx.stroke();
  }
}

function drawLabels(ctx, labels, bones, s) {
  const byIndex = new Map(labels.map((l) => [l.label, l]));
  const px = (l) => [(l.u + 0.5) * s, (l.v + 0.5) * s];
  const labelled = (l) => l && l.visibility > 0 && l.u !== null && l.v !== null;
  if (overlays.skeleton) {
    ctx.strokeStyle = COLOURS.skeleton;
    ctx.lineWidth = 2;
    ctx.beginPath();
    for (const [a, b] of bones) {
      const la = byIndex.get(a), lb = byIndex.get(b);
      if (!labelled(la) || !labelled(lb)) continue;
      ctx.moveTo(...px(la));
      ctx.lineTo(...px(lb));
    }
    ctx.stroke();
  }
  if (overlays.labels)
    for (const l of labels)
      if (labelled(l)) dot(ctx, ...px(l), 4, l.visibility === 2 ? COLOURS.visible : COLOURS.occluded);
}

function drawFisheye(view) {
  const { canvas, image, data } = view;
  const ctx = canvas.getContext('2d');
  ctx.drawImage(image, 0, 0, canvas.width, canvas.height);
  const s = canvas.width / (data.width || canvas.width);
  if (overlays.circle) {
    ctx.lineWidth = 2;
    if (data.image_circle) {
      ctx.strokeStyle = COLOURS.circle;
      ctx.beginPath();
      ctx.arc((data.image_circle.u + 0.5) * s, (data.image_circle.v + 0.5) * s, data.image_circle.r * s, 0, 2 * Math.PI);
      ctx.stroke();
    }
    if (data.fov_outline.length > 2) {
      ctx.strokeStyle = COLOURS.fov;
      ctx.setLineDash([6, 4]);
      ctx.beginPath();
      data.fov_outline.forEach((p, i) => (i ? ctx.lineTo : ctx.moveTo).call(ctx, (p[0] + 0.5) * s, (p[1] + 0.5) * s));
      ctx.closePath();
      ctx.stroke();
      ctx.setLineDash([]);
    }
  }
  drawLabels(ctx, data.labels, state.frame.bones, s);
}

function drawSample(view) {
  const { canvas, image, data } = view;
  const ctx = canvas.getContext('2d');
  ctx.drawImage(image, 0, 0, canvas.width, canvas.height);
  drawLabels(ctx, data.labels, state.frame.bones, canvas.width / data.width);
}

let redrawPending = false;
function redraw() {
  // Coalesced: several toggles in one frame redraw once.
  if (redrawPending) return;
  redrawPending = true;
  requestAnimationFrame(() => {
    redrawPending = false;
    for (const v of state.views) if (v.image) v.draw(v);
    state.redraws = (state.redraws || 0) + 1;
  });
}

function drawTimeline() {
  const canvas = document.getElementById('timeline');
  if (!canvas || !state.summary) return;
  const dpr = window.devicePixelRatio || 1;
  canvas.width = Math.max(1, Math.round(canvas.clientWidth * dpr));
  canvas.height = Math.round(56 * dpr);
  const ctx = canvas.getContext('2d');
  const frames = state.summary.frames;
  const n = Math.max(1, frames.length ? frames[frames.length - 1].index + 1 : 1);
  const w = canvas.width / n, h = canvas.height;
  const rigColour = { ok: '#43a047', single_view: '#fbc02d', interpolated: '#1e88e5', missing: '#e53935' };
  ctx.clearRect(0, 0, canvas.width, h);
  for (const f of frames) {
    const x = f.index * w;
    // Rig pose status as the bar's colour; its height grows with the fit's RMS (1 px = full).
    const rms = f.rms_px === null || f.rms_px === undefined ? 1 : Math.min(1, f.rms_px);
    const bar = f.rig ? 0.35 + 0.45 * rms : 0.2;
    ctx.fillStyle = f.rig ? rigColour[f.rig] : '#555';
    ctx.fillRect(x, h * (1 - bar), Math.max(1, w - (w > 3 ? 1 : 0)), h * bar);
    // Labelled frames: a cyan strip; flagged QC: a red mark on top.
    if (f.labels > 0) { ctx.fillStyle = COLOURS.visible; ctx.fillRect(x, h * 0.08, Math.max(1, w - 1), h * 0.06); }
    if (f.qc_flagged > 0) { ctx.fillStyle = '#ff1744'; ctx.fillRect(x, 0, Math.max(1, w - 1), h * 0.08); }
  }
  if (state.frame) {
    ctx.strokeStyle = '#fff';
    ctx.lineWidth = 2 * dpr;
    ctx.strokeRect(state.frame.index * w + 1, 1, Math.max(2, w - 2), h - 2);
  }
}

function frameIndices() {
  return state.summary ? state.summary.frames.map((f) => f.index) : [];
}

function goFrame(index, replace) {
  const f = state.frame;
  if (!f) return;
  const url = frameUrl(f.session, f.sequence, index);
  if (replace) history.replaceState(null, '', url); else history.pushState(null, '', url);
  route();
}

function step(key) {
  const idx = frameIndices();
  if (!idx.length || !state.frame) return;
  const at = idx.indexOf(state.frame.index);
  let next = null;
  if (key === 'ArrowRight') next = idx[Math.min(idx.length - 1, at + 1)];
  else if (key === 'ArrowLeft') next = idx[Math.max(0, at - 1)];
  else if (key === 'Home') next = idx[0];
  else if (key === 'End') next = idx[idx.length - 1];
  if (next !== null && next !== state.frame.index) goFrame(next);
}

function figure(canvas, caption, extra) {
  const fig = el('figure', {}, canvas, el('figcaption', {}, ...caption));
  if (extra) fig.append(extra);
  return fig;
}

function legend() {
  const item = (colour, text) => el('span', {}, el('span', { class: 'swatch', style: `background:${colour}` }), text);
  return el('p', { class: 'legend muted' }, item(COLOURS.detections, 'detected corner'), item(COLOURS.board, 'reprojected board'),
    item(COLOURS.visible, 'visible (2)'), item(COLOURS.occluded, 'occluded (1)'), item('#fff', 'skeleton'),
    item(COLOURS.circle, 'image circle'), item(COLOURS.fov, 'valid field of view'));
}

async function rerender(sample, out) {
  out.textContent = 're-rendering…';
  try {
    const r = await getJson(`/api/sample/${sample.id}/rerender`, { method: 'POST' });
    out.textContent = r.identical
      ? `bit-identical to the stored file (${r.stored_bytes} bytes, ${r.rerender_ms.toFixed(0)} ms)`
      : `DIFFERS from the stored file at byte ${r.first_difference} (${r.stored_bytes} vs ${r.rerendered_bytes} bytes)`;
    out.className = r.identical ? '' : 'error';
  } catch (e) {
    out.textContent = String(e.message || e);
    out.className = 'error';
  }
}

async function renderFrame(session, sequence, indexText) {
  const token = ++state.token;
  toggles.hidden = false;
  state.ready = false;
  document.body.dataset.ready = '0';
  const key = `${session}\u0000${sequence}`;
  const base = `/api/session/${encodeURIComponent(session)}/sequence/${encodeURIComponent(sequence)}`;
  const [summary, frame] = await Promise.all([
    state.summaryKey === key ? state.summary : getJson(base),
    getJson(`${base}/frame/${encodeURIComponent(indexText)}`),
  ]);
  if (token !== state.token) return;
  state.summary = summary;
  state.summaryKey = key;
  state.frame = frame;
  setCrumbs([[session, `/session/${encodeURIComponent(session)}`], [sequence, frameUrl(session, sequence, summary.frames.length ? summary.frames[0].index : 0)], [`frame ${frame.index}`, null]]);
  document.title = `${session} / ${sequence} / ${frame.index} — EgoCap viewer`;

  const rig = frame.rig_pose;
  const info = el('p', { class: 'frameinfo' },
    el('b', { text: `frame ${frame.index}` }), ` of ${summary.frames.length} · t = ${frame.timestamp_s.toFixed(3)} s · rig pose `,
    rig ? el('span', { class: `pill ${rig.status}`, text: rig.status.replace('_', ' ') }) : el('span', { class: 'pill none', text: 'none' }),
    rig ? ` ${rig.num_views} views, ${rig.num_corners} corners, RMS ${rig.rms_px === null ? '–' : rig.rms_px.toFixed(3)} px` : '',
    frame.qc.length ? ` · QC: ${frame.qc.filter((q) => q.flagged).length} flagged of ${frame.qc.length}` : '',
    el('span', { class: 'muted', text: ' · ←/→ Home/End to scrub, click the timeline to jump' }));
  const views = [];
  const staticGrid = el('div', { class: 'grid static' });
  for (const v of frame.static_views) {
    const canvas = el('canvas', { 'data-camera': v.camera, width: 320, height: 256 });
    const caption = el('span', { text: v.status === 'ok' ? '' : v.status });
    staticGrid.append(figure(canvas, [el('span', { text: v.camera }), caption]));
    views.push({ kind: 'static', canvas, data: v, draw: drawStatic, caption });
  }
  const fisheyeGrid = el('div', { class: 'grid fisheye' });
  const samples = [];
  for (const v of frame.fisheye_views) {
    const canvas = el('canvas', { 'data-camera': v.camera, width: 640, height: 512 });
    const counts = [0, 0, 0];
    for (const l of v.labels) counts[l.visibility] += 1;
    fisheyeGrid.append(figure(canvas, [el('span', { text: v.camera }),
      el('span', { text: v.labels.length ? `${counts[2]} visible, ${counts[1]} occluded, ${counts[0]} not labelled` : 'no labels' })]));
    views.push({ kind: 'fisheye', canvas, data: v, draw: drawFisheye });
    for (const smp of v.samples) samples.push([v.camera, smp]);
  }
  const sampleGrid = el('div', { class: 'grid samples' });
  for (const [camera, smp] of samples) {
    const canvas = el('canvas', { 'data-sample': smp.id, width: 320, height: 256 });
    const out = el('div', { class: 'muted' });
    const button = el('button', { text: 're-render', title: 'augment --rerender: render again from the stored settings and compare bytes' });
    button.addEventListener('click', () => rerender(smp, out));
    if (!frame.features.rerender) button.disabled = true;
    const details = el('details', {}, el('summary', { text: 'settings' }), el('pre', { text: JSON.stringify(smp.params, null, 1) }));
    sampleGrid.append(figure(canvas, [el('span', { text: `sample ${smp.id} · ${camera} · seed ${smp.job_seed} #${smp.sample_index}` }), button],
      el('div', {}, out, details)));
    views.push({ kind: 'sample', canvas, data: smp, draw: drawSample, url: `${smp.image}${smp.image.includes('?') ? '&' : '?'}w=320` });
  }
  const body = [el('canvas', { id: 'timeline' }), info, legend(), el('h2', { text: 'Studio views' }), staticGrid,
    el('h2', { text: 'Fisheye views' }), fisheyeGrid];
  if (samples.length) body.push(el('h2', { text: `Augmented samples (${samples.length})` }), sampleGrid);
  main.replaceChildren(...body);
  document.getElementById('timeline').addEventListener('click', (ev) => {
    const r = ev.currentTarget.getBoundingClientRect();
    const idx = frameIndices();
    if (!idx.length) return;
    const n = idx[idx.length - 1] + 1;
    const want = Math.floor(((ev.clientX - r.left) / r.width) * n);
    const best = idx.reduce((a, b) => (Math.abs(b - want) < Math.abs(a - want) ? b : a), idx[0]);
    if (best !== state.frame.index) goFrame(best);
  });
  state.views = views;
  drawTimeline();

  await Promise.all(views.map(async (v) => {
    const url = v.url || v.data.image;
    if (!url) return;
    try {
      v.image = await loadImage(url);
    } catch (e) {
      if (v.caption) v.caption.textContent = 'image did not load';
      return;
    }
    if (token !== state.token) return;
    v.canvas.width = v.image.naturalWidth;
    v.canvas.height = v.image.naturalHeight;
    v.draw(v);
  }));
  if (token !== state.token) return;
  state.ready = true;
  document.body.dataset.ready = '1';
  document.body.dataset.frame = String(frame.index);
  // Detections last: they may take a detector's time on a cold frame.
  let detected = 0;
  await Promise.all(views.filter((v) => v.kind === 'static' && v.data.detections).map(async (v) => {
    try {
      const d = await getJson(v.data.detections);
      if (token !== state.token) return;
      v.corners = d.corners;
      if (v.caption) v.caption.textContent = `${d.corners.length} corners detected`;
      if (v.image) v.draw(v);
    } catch (e) {
      if (v.caption) v.caption.textContent = String(e.message || e);
    }
    detected += 1;
  }));
  if (token === state.token) document.body.dataset.detections = String(detected);
}

// --- routing ----------------------------------------------------------------------
async function route() {
  const parts = location.pathname.split('/').filter((p) => p.length).map(decodeURIComponent);
  try {
    if (parts.length === 0) await renderSessions(null);
    else if (parts[0] === 'session' && parts.length === 2) await renderSessions(parts[1]);
    else if (parts[0] === 'session' && parts[2] === 'sequence' && parts.length === 4) {
      const summary = await getJson(`/api/session/${encodeURIComponent(parts[1])}/sequence/${encodeURIComponent(parts[3])}`);
      const first = summary.frames.length ? summary.frames[0].index : 0;
      history.replaceState(null, '', frameUrl(parts[1], parts[3], first));
      await renderFrame(parts[1], parts[3], String(first));
    } else if (parts[0] === 'session' && parts[2] === 'sequence' && parts[4] === 'frame' && parts.length === 6)
      await renderFrame(parts[1], parts[3], parts[5]);
    else throw new Error(`no such view: ${location.pathname}`);
  } catch (e) {
    showError(e);
  }
}

document.addEventListener('keydown', (ev) => {
  if (ev.target instanceof HTMLInputElement || ev.altKey || ev.ctrlKey || ev.metaKey) return;
  if (['ArrowRight', 'ArrowLeft', 'Home', 'End'].includes(ev.key) && state.frame && !toggles.hidden) {
    ev.preventDefault();
    step(ev.key);
  }
});
for (const box of toggles.querySelectorAll('input[data-overlay]')) {
  box.addEventListener('change', () => { overlays[box.dataset.overlay] = box.checked; redraw(); });
}
window.addEventListener('popstate', route);
window.addEventListener('resize', drawTimeline);
route();
