// The browser client of sculpt-server (docs/web.md): the create form (a primitive up to the
// server's limits, or an uploaded file) and the sessions made in this browser, and with
// ?session=ID&key=KEY the live session: replica, viewer, brush, status overlay, people,
// share links, downloads. A viewer key's page is read-only.

import './style.css';
import { BrushPanel, Stroker } from './brush.js';
import { download, EXPORT_FORMATS, loadLimits, readUpload } from './files.js';
import { People } from './people.js';
import { Predictor } from './predict.js';
import { Progress } from './progress.js';
import { Replica } from './replica.js';
import { Connection, num } from './net.js';
import { Viewer } from './viewer.js';
import { serverMessage } from './words.js';

/* global DECODE_WORKER */
// the decode worker's file beside this bundle (assets/decode-<hash>.js, scripts/build.mjs)
const DECODE_WORKER_URL = new URL(`./${DECODE_WORKER}`, import.meta.url);

const $ = (sel) => document.querySelector(sel);
const params = new URLSearchParams(location.search);
const sessionId = params.get('session') || '';
const linkKey = params.get('key') || '';

// --- display name ---------------------------------------------------------------------
// at most 64 bytes of UTF-8 (Hello.display_name), cut at a character
function clampName(name) {
  const encoder = new TextEncoder();
  let out = '';
  for (const ch of name) {
    if (encoder.encode(out + ch).length > 64) break;
    out += ch;
  }
  return out;
}

function displayName() {
  let name = params.get('name') || localStorage.getItem('sculpt.name');
  if (!name) name = `guest-${Math.floor(Math.random() * 9000 + 1000)}`;
  return clampName(name);
}
// note: kept in localStorage across reloads; a change while in a session is a Rename the
// others see in their people list
const nameInput = $('#display-name');
nameInput.value = displayName();
nameInput.addEventListener('change', () => {
  const v = clampName(nameInput.value.trim());
  if (!v) return;
  nameInput.value = v;
  localStorage.setItem('sculpt.name', v);
  if (net && net.connected && !readOnly) net.send({ rename: { displayName: v } });
});

// --- undo identity --------------------------------------------------------------------
// Hello.author, whose strokes this page undoes (docs/server.md, "Undo"): the server gives
// one in the first Joined; the page keeps it per session in localStorage, as it keeps the
// name, so a reload rejoins as the same author and Ctrl+Z still takes back the strokes made
// before it. (Two tabs of one browser in one session are one author, as they are one name.)
const AUTHORS_KEY = 'sculpt.authors';
const MAX_AUTHORS = 100;  // sessions remembered, the newest first
const AUTHOR_RE = /^[A-Za-z0-9_-]{16,128}$/;  // what the server takes (else it refuses the Hello)
function authors() {
  try {
    const list = JSON.parse(localStorage.getItem(AUTHORS_KEY) || '[]');
    return Array.isArray(list) ? list.filter((a) => a && typeof a.session === 'string' && AUTHOR_RE.test(a.author)) : [];
  } catch {
    return [];
  }
}
function storedAuthor(id) {
  const entry = authors().find((a) => a.session === id);
  return entry ? entry.author : '';
}
function keepAuthor(id, author) {
  if (!AUTHOR_RE.test(author || '') || storedAuthor(id) === author) return;
  const list = [{ session: id, author }, ...authors().filter((a) => a.session !== id)];
  localStorage.setItem(AUTHORS_KEY, JSON.stringify(list.slice(0, MAX_AUTHORS)));
}

// --- sessions (POST /api/sessions) ----------------------------------------------------
// The server lists sessions to its operator only; the page remembers the ones created in
// this browser, with their keys (localStorage: they are this browser's to share).
async function api(method, body) {
  const res = await fetch('/api/sessions', {
    method,
    headers: body ? { 'Content-Type': 'application/json' } : {},
    body: body ? JSON.stringify(body) : undefined,
  });
  const data = await res.json().catch(() => ({ message: `HTTP ${res.status}` }));
  if (!res.ok) throw new Error(data.message || `HTTP ${res.status}`);
  return data;
}

const SESSIONS_KEY = 'sculpt.sessions';
function mySessions() {
  try {
    const list = JSON.parse(localStorage.getItem(SESSIONS_KEY) || '[]');
    return Array.isArray(list) ? list : [];
  } catch {
    return [];
  }
}
function remember(info) {
  const list = mySessions().filter((s) => s.id !== info.session_id);
  list.unshift({
    id: info.session_id, name: info.name, editorKey: info.editor_key, viewerKey: info.viewer_key,
  });
  localStorage.setItem(SESSIONS_KEY, JSON.stringify(list.slice(0, 50)));
}

// ?session=ID&key=KEY of this page
function link(id, key) {
  const q = new URLSearchParams({ session: id, key });
  return `${location.origin}${location.pathname}?${q}`;
}

function refreshSessions() {
  const list = $('#session-list');
  const sessions = mySessions();
  list.replaceChildren(...sessions.map((s) => {
    const li = document.createElement('li');
    const a = document.createElement('a');
    a.href = link(s.id, s.editorKey);
    a.textContent = s.name;
    if (s.id === sessionId) li.className = 'current';
    li.append(a);
    return li;
  }));
  if (!sessions.length) {
    list.innerHTML = '<li class="empty">none created in this browser: create one, or open a link</li>';
  }
}

// the base menu: every primitive, the icosphere at every level the server allows
let limits = null;
async function fillBaseMenu() {
  limits = await loadLimits();
  const select = $('#new-primitive');
  const options = [];
  // note: one formatter: toLocaleString makes one per call (tens of ms at page start)
  const fmt = new Intl.NumberFormat('en').format;
  for (const p of limits.primitives) {
    if (p === 'icosphere') {
      for (let level = 0; level <= limits.max_icosphere_level; ++level) {
        options.push(new Option(`sphere, level ${level} (${fmt(20 * 4 ** level)} faces)`, `icosphere:${level}`));
      }
    } else {
      const faces = { cube: 12, plane: 2048, torus: 3072 }[p];
      options.push(new Option(faces ? `${p} (${fmt(faces)} faces)` : p, p));
    }
  }
  select.replaceChildren(...options);
  select.value = limits.max_icosphere_level >= 4 ? 'icosphere:4' : options[0].value;
  $('#upload-hint').textContent = `or start from a mesh file (.obj, .ply, .glb, .drc; up to ${(limits.max_upload_bytes / 2 ** 20).toFixed(0)} MiB and ${fmt(limits.max_session_faces)} faces)`;
}

async function create(base) {
  const name = $('#new-name').value.trim() || 'untitled';
  const info = await api('POST', { name, base });
  remember(info);
  location.href = link(info.session_id, info.editor_key);
}

$('#create-form').addEventListener('submit', async (e) => {
  e.preventDefault();
  const button = $('#create-button');
  button.disabled = true;
  try {
    await create({ primitive: $('#new-primitive').value });
  } catch (err) {
    toast(`Cannot create the session: ${err.message}`);
    button.disabled = false;
  }
});

$('#upload').addEventListener('change', async (e) => {
  const input = e.target;
  const file = input.files && input.files[0];
  if (!file) return;
  const status = $('#upload-status');
  status.hidden = false;
  status.dataset.state = 'busy';
  status.textContent = `reading ${file.name}…`;
  try {
    const base = await readUpload(file, limits);
    status.textContent = `starting a session from ${file.name}…`;
    if (!$('#new-name').value.trim()) $('#new-name').value = file.name.replace(/\.[^.]*$/, '');
    await create(base);
  } catch (err) {
    // note: the server's reason names the line or element ("upload:12: malformed ...")
    status.dataset.state = 'error';
    status.textContent = `Cannot start a session from ${file.name}: ${err.message}`;
    input.value = '';
  }
});

// the share links: both of a session this browser created (it alone knows both keys),
// else the link this page was opened with (an editor's or a viewer's, once Joined says)
function showShareLinks() {
  const mine = mySessions().find((s) => s.id === sessionId);
  const both = mine && mine.editorKey && mine.viewerKey;
  $('#editor-link').value = both ? link(sessionId, mine.editorKey) : linkKey ? link(sessionId, linkKey) : '';
  $('#viewer-link').value = both ? link(sessionId, mine.viewerKey) : '';
  $('#viewer-row').hidden = !both;
  $('#copy-viewer-link').hidden = !both;
  $('#share').hidden = !$('#editor-link').value;
}
// once joined: a link that is not this browser's own says which kind it is
function labelOwnLink() {
  if (!$('#viewer-row').hidden) return;
  $('#editor-label').textContent = readOnly ? 'viewer' : 'editor';
  $('#copy-editor-link').textContent = readOnly ? 'copy viewer link' : 'copy editor link';
}
async function copyLink(input) {
  input.select();
  try {
    await navigator.clipboard.writeText(input.value);
    toast('link copied');
  } catch {
    toast('select the link and copy it (the clipboard is not available here)');
  }
}
$('#copy-editor-link').addEventListener('click', () => copyLink($('#editor-link')));
$('#copy-viewer-link').addEventListener('click', () => copyLink($('#viewer-link')));

refreshSessions();
fillBaseMenu();

// --- downloads (GET /api/export) ------------------------------------------------------
for (const [value, label] of EXPORT_FORMATS) $('#export-format').add(new Option(label, value));
$('#download').addEventListener('click', async () => {
  const format = $('#export-format').value;
  const button = $('#download');
  button.disabled = true;
  try {
    const name = $('#session-name').textContent || sessionId;
    const got = await download(sessionId, linkKey, format, name);
    lastDownload = got;
    toast(`saved ${got.name} (${(got.bytes / 1024).toFixed(0)} KiB, the session at seq ${got.seq})`);
  } catch (err) {
    toast(`Cannot download the session: ${err.message}`);
  } finally {
    button.disabled = false;
  }
});
let lastDownload = null;

// --- the panel: collapsible (a phone's screen is mostly the model) --------------------
const smallScreen = window.matchMedia('(max-width: 600px)');
function setPanelOpen(open) {
  document.body.classList.toggle('panel-closed', !open);
  $('#panel-toggle').setAttribute('aria-expanded', String(open));
  $('#panel-toggle').textContent = open ? 'hide panel' : 'panel';
}
$('#panel-toggle').addEventListener('click', () => setPanelOpen(document.body.classList.contains('panel-closed')));
// note: in a session on a small screen the panel starts closed: the model comes first
setPanelOpen(!(smallScreen.matches && sessionId));

// --- messages -------------------------------------------------------------------------
let toastTimer = null;
function toast(text) {
  const t = $('#toast');
  t.textContent = text;
  t.hidden = false;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => { t.hidden = true; }, 4000);
}

// --- the live session -----------------------------------------------------------------
const viewer = new Viewer($('#stage'));
const progress = new Progress($('#stage'));
// note: the panel calls back from its constructor too, hence its own argument
const panel = new BrushPanel($('#brush'), (p) => {
  const b = p.settings();
  viewer.setSymmetry([b.mirrorX, b.mirrorY, b.mirrorZ]);
});
const people = new People($('#people-list'));
let net = null;
let replica = null;
let predictor = null;  // ?predict=0 turns local prediction off (the tests' reference page)
const predicting = params.get('predict') !== '0';
let ownId = 0;
let readOnly = false;  // joined with the viewer key (Joined.participant_id 0)
let framed = false;
let sessionFaces = 0;  // Joined.session.faces: the size of the snapshot that follows
let lastError = '';
const dabSent = new Map();  // Dab.client_seq -> send time (ms)
let latencyMs = NaN;
// the first snapshot: when its bytes arrived, when its first chunks and all of it were drawn
const load = { arrived: 0, parsed: 0, firstChunk: 0, applied: 0, drawn: 0, workerMs: 0, bytes: 0, timing: null, frameMs: 0 };
// since the connection dropped, until it is back: { restarted } (the server shut down or
// could not be reached meanwhile: it went away and came back)
let dropped = null;

const stroker = new Stroker({
  viewer, panel, net: () => (readOnly ? null : net),
  onBegin: (brush) => { if (predictor) predictor.begin(brush); },
  onDab: (seq, hit, pressure) => {
    dabSent.set(seq, performance.now());
    if (dabSent.size > 4096) dabSent.delete(dabSent.keys().next().value);
    if (predictor) predictor.dab(seq, { point: hit.point, normal: hit.normal, pressure });
  },
  onEnd: () => { if (predictor) predictor.end(); },
  onPaused: () => {
    toast(net && net.state === 'closed' ? 'Sculpting is off: this page is disconnected (see above).' : 'Sculpting is paused until the server answers again.');
  },
});

// The connection's state in words (net.js: { text, reason, retryMs }): the banner says what
// happened and what to do; the server's own message, without its code, is the detail line.
function setState(state, info = {}) {
  // note: a stroke does not survive a reconnect: its dabs will never be echoed
  if (predictor && state !== 'connected') predictor.reset();
  const el = $('#state');
  el.textContent = state;
  el.dataset.state = state;
  const banner = $('#banner');
  const detail = serverMessage(info.reason);
  if (state === 'reconnecting' || state === 'closed' || state === 'stalled') {
    let text = info.text || '';
    if (state === 'reconnecting') {
      if (info.retryMs !== undefined) text += ` (next try in ${(info.retryMs / 1000).toFixed(1)} s)`;
      text += ' Sculpting is paused.';
      if (!dropped) dropped = { restarted: false };
      if (/UNAVAILABLE|shutting down|cannot reach the server/.test(info.reason || '')) dropped.restarted = true;
    }
    banner.replaceChildren(document.createTextNode(text));
    if (detail && state === 'closed') {
      const small = document.createElement('small');
      small.textContent = `The server said: ${detail}`;
      banner.append(small);
    }
    banner.hidden = false;
    banner.dataset.state = state;
    if (stroker.stroking) stroker.up(null);
  } else if (state === 'connected') {
    banner.hidden = true;
    if (dropped) {
      toast(dropped.restarted ? 'The server restarted; you are back.' : 'Reconnected; you are back.');
      dropped = null;
    }
  } else if (state !== 'connecting') {
    banner.hidden = true;
  }
  if (info.reason) lastError = info.reason;
}

function onMessage(m) {
  switch (m.message) {
    case 'joined':
      ownId = m.joined.participantId;
      keepAuthor(sessionId, m.joined.author);
      // note: the server decides what the key opens; id 0 is a viewer, whose events it refuses
      readOnly = ownId === 0;
      labelOwnLink();
      document.body.classList.toggle('read-only', readOnly);
      $('#read-only').hidden = !readOnly;
      $('#session-name').textContent = m.joined.session ? m.joined.session.name : sessionId;
      document.title = `${$('#session-name').textContent} · sculpt`;
      // note: the first join always gets a snapshot; a resume may get a delta instead
      if (!framed && m.joined.session) progress.receiving(m.joined.session.faces);
      sessionFaces = m.joined.session ? m.joined.session.faces : 0;
      break;
    case 'snapshot':
      if (!load.arrived) {
        load.arrived = net.receivedAt;
        load.parsed = performance.now();
        load.bytes = m.snapshot.chunks.reduce((n, c) => n + c.draco.length, 0);
      }
      // note: the first snapshot's room in the buffers at once (its faces from Joined;
      // vertices, with the copies on chunk seams, about 0.65 per face at 160 faces a chunk)
      if (!viewer.packed.chunks.size && sessionFaces) viewer.packed.reserve(Math.ceil(0.7 * sessionFaces), sessionFaces);
      // note: and no frame until all of it is in (progress.js says how far it is): a frame
      // now would upload the empty buffers, and again with the mesh in them
      viewer.holding = true;
      if (!framed) {
        viewer.frame(m.snapshot.grid || {});
        panel.setScale(viewer.scale);
        framed = true;
      }
      replica.applySnapshot(m.snapshot);
      break;
    case 'delta':
      replica.applyDelta(m.delta);
      break;
    case 'presence':
      viewer.setPresence(m.presence.participants, ownId);
      people.update(m.presence, ownId);
      $('#participants').textContent = String(m.presence.participants.length);
      showBusy(!!m.presence.serverBusy, m.presence.lagMs || 0);
      break;
    case 'error':
      lastError = m.error.message;
      toast(`The server refused that: ${m.error.message}`);
      break;
    default:
      break;
  }
}

// a whole snapshot or delta is in the replica (and on the way to the canvas)
function onApplied(kind, message) {
  if (kind === 'snapshot') {
    if (!load.applied) {
      load.applied = performance.now();
      load.workerMs = replica.workerMs;
      load.timing = replica.timing;
    }
    // note: the viewer's loop asked for the next frame first: it has rendered when this runs
    if (!load.drawn) {
      requestAnimationFrame(() => {
        if (load.drawn) return;
        load.drawn = performance.now();
        load.frameMs = viewer.frameTimes(1)[0] || 0;
      });
    }
    progress.done();
    if (predictor) predictor.reset();
    return;
  }
  if (predictor) predictor.serverApplied(message);
  const now = performance.now();
  for (const d of message.dabs) {
    const seq = num(d);
    const t = dabSent.get(seq);
    if (t === undefined) continue;
    dabSent.delete(seq);
    const ms = now - t;
    latencyMs = Number.isNaN(latencyMs) ? ms : latencyMs * 0.8 + ms * 0.2;
  }
}

async function join() {
  $('#session-name').textContent = sessionId;
  setState('loading', '');
  replica = new Replica(DECODE_WORKER_URL, {
    onChunk: (id, chunk, old) => {
      viewer.setChunk(id, chunk);
      if (!load.firstChunk) load.firstChunk = performance.now();
      if (predictor) predictor.serverChunk(id, chunk, old);
    },
    onRemove: (id) => viewer.removeChunk(id),
    onApplied,
    onProgress: (decoded, total) => {
      viewer.holding = decoded < total;
      progress.decoding(decoded, total);
    },
    onError: (text) => {
      progress.done();
      viewer.holding = false;
      if (net) net.dispose();
      setState('closed', { text });
    },
  });
  if (predicting) predictor = new Predictor({ packed: viewer.packed, replica, onChange: () => { viewer.dirty = true; } });
  net = new Connection({
    sessionId,
    key: linkKey,
    author: storedAuthor(sessionId),
    displayName: clampName(nameInput.value.trim()) || 'guest',
    resumeSeq: () => (replica ? replica.seq : 0),
    onMessage,
    onState: setState,
  });
  // note: the decoders load before the session's bytes come (a snapshot is not held up)
  if (await replica.ready) net.connect();
}

if (sessionId) {
  document.body.classList.add('in-session');
  showShareLinks();
  join();
} else {
  document.body.classList.add('no-session');
  setState('no session');
}

// --- undo / redo / wireframe ----------------------------------------------------------
function undo() { if (net && !readOnly) net.send({ event: { undo: {} } }); }
function redo() { if (net && !readOnly) net.send({ event: { redo: {} } }); }
$('#undo').addEventListener('click', undo);
$('#redo').addEventListener('click', redo);
const wire = $('#wireframe');
wire.addEventListener('change', () => viewer.setWireframe(wire.checked));

window.addEventListener('keydown', (e) => {
  if (e.target instanceof HTMLInputElement && e.target.type === 'text') return;
  const key = e.key.toLowerCase();
  if ((e.ctrlKey || e.metaKey) && key === 'z') {
    e.preventDefault();
    if (e.shiftKey) redo(); else undo();
  } else if ((e.ctrlKey || e.metaKey) && key === 'y') {
    e.preventDefault();
    redo();
  } else if (!e.ctrlKey && !e.metaKey && !e.altKey && key === 'w') {
    wire.checked = !wire.checked;
    viewer.setWireframe(wire.checked);
  } else if (key === '[' || key === ']') {
    panel.radius = panel.radius * (key === ']' ? 1.15 : 1 / 1.15);
    stroker.refreshRing();  // note: at once, not at the next pointer move
  } else if (key === 'f' && !e.ctrlKey && !e.metaKey && !e.altKey) {
    stroker.resizeKey = true;
  }
  ringMode(e);
});
window.addEventListener('keyup', (e) => {
  if (e.key.toLowerCase() === 'f') stroker.resizeKey = false;
  ringMode(e);
});
window.addEventListener('blur', () => {
  stroker.resizeKey = false;
  viewer.setRingMode('normal');
});
// the ring says what a drag would do: Shift smooths, Ctrl inverts
function ringMode(e) {
  viewer.setRingMode(e.shiftKey ? 'smooth' : e.ctrlKey && !panel.drags ? 'invert' : 'normal');
}

// --- status overlay -------------------------------------------------------------------
let lastBytes = 0;
let lastT = performance.now();
let rate = 0;
setInterval(() => {
  const now = performance.now();
  const bytes = net ? net.bytesIn : 0;
  rate = ((bytes - lastBytes) * 1000) / Math.max(1, now - lastT);
  lastBytes = bytes;
  lastT = now;
  $('#faces').textContent = String(replica ? replica.faces : 0);
  $('#seq').textContent = String(replica ? replica.seq : 0);
  $('#latency').textContent = Number.isNaN(latencyMs) ? '–' : `${latencyMs.toFixed(0)} ms`;
  $('#rate').textContent = formatRate(rate);
}, 250);

// the server tells a session that fell far behind (Presence.server_busy): every dab still
// lands, later than usual, so say so instead of leaving the sculptor guessing
function showBusy(busy, lagMs) {
  let row = $('#busy');
  if (!row) {
    row = document.createElement('div');
    row.id = 'busy';
    row.className = 'busy';
    $('#status').appendChild(row);
  }
  row.hidden = !busy;
  row.textContent = busy ? `server busy (${(lagMs / 1000).toFixed(1)} s behind)` : '';
}

function formatRate(r) {
  if (r >= 1 << 20) return `${(r / (1 << 20)).toFixed(1)} MiB/s`;
  if (r >= 1024) return `${(r / 1024).toFixed(1)} KiB/s`;
  return `${r.toFixed(0)} B/s`;
}

// leaving the page: a clean close (the server ends our stroke at once), GPU memory freed
window.addEventListener('pagehide', () => {
  if (net) net.dispose();
  if (replica) replica.dispose();
  viewer.dispose();
});
// back from the back/forward cache: everything was disposed, start over
window.addEventListener('pageshow', (e) => { if (e.persisted) location.reload(); });

// --- the hook the end-to-end test reads (tests/e2e) -----------------------------------
// FNV-1a over the float bits of every chunk's positions, in chunk id order
function positionHash(positionsOf) {
  let h = 0x811c9dc5;
  for (const id of [...replica.chunks.keys()].sort((a, b) => a - b)) {
    const words = new Uint32Array(Float32Array.from(positionsOf(id)).buffer);
    for (const w of words) {
      h ^= w;
      h = Math.imul(h, 0x01000193) >>> 0;
    }
  }
  return h.toString(16).padStart(8, '0');
}

window.sculptTest = {
  faces: () => (replica ? replica.faces : 0),
  seq: () => (replica ? replica.seq : 0),
  chunks: () => (replica ? replica.chunks.size : 0),
  hash: () => (replica ? replica.hash() : ''),
  connected: () => !!(net && net.connected),
  state: () => (net ? net.state : 'none'),
  participantId: () => ownId,
  // the labels of the other participants' cursors ("name #id")
  labels: () => [...viewer.cursors.values()].map((c) => c.el.textContent),
  readOnly: () => readOnly,
  editorLink: () => $('#editor-link').value,
  viewerLink: () => $('#viewer-link').value,
  dabsSent: () => stroker.dabs,
  busy: () => !!($('#busy') && !$('#busy').hidden),
  pendingDabs: () => dabSent.size,
  latencyMs: () => latencyMs,
  lastError: () => lastError,
  frames: () => viewer.frames,
  // the newest change is on the canvas (nothing received is still decoding)
  drawn: () => viewer.frames > 0 && !viewer.dirty && !(replica && replica.busy),
  drawCalls: () => viewer.renderer.info.render.calls,  // of the newest frame
  frameTimes: (n) => viewer.frameTimes(n),              // JavaScript ms per rendered frame
  loading: () => progress.shown,
  loadSteps: () => progress.steps,  // progress updates shown while the snapshot decoded
  // ms from the first snapshot's bytes to its first chunk in the buffers, to all of it in
  // them (decoded and packed) and to the frame that drew all of it; the worker's decoding
  // time of it
  // (and where it went: parsing the message, posting it to the workers, the main thread
  // applying their answers, the JavaScript of the frame that drew it)
  firstRender: () => (load.drawn ? {
    firstChunkMs: load.firstChunk - load.arrived, appliedMs: load.applied - load.arrived, drawnMs: load.drawn - load.arrived,
    workerMs: load.workerMs, bytes: load.bytes, parseMs: load.parsed - load.arrived, ...load.timing, frameMs: load.frameMs,
  } : null),
  // turns the camera about the target by `radians` (the frame-time measurement)
  orbit: (radians) => {
    const t = viewer.controls.target;
    viewer.camera.position.sub(t).applyAxisAngle(viewer.camera.up, radians).add(t);
    viewer.camera.lookAt(t);
    viewer.dirty = true;
  },
  wireframe: (on) => viewer.setWireframe(on),

  // prediction: the figures since measurePrediction() (Predictor.report()), the dabs not
  // yet in the server's geometry, and hashes of what is drawn and of the server's geometry
  measurePrediction: () => { if (predictor) predictor.startMeasuring(); },
  prediction: () => (predictor ? { ...(predictor.measured ? predictor.report() : {}), pending: predictor.pending.length, predictMs: predictor.predictMs } : null),
  drawnHash: () => positionHash((id) => viewer.packed.chunks.get(id).positions()),
  serverHash: () => positionHash((id) => replica.chunks.get(id).positions),
  // screen position of a world point (for aiming a drag)
  project: (x, y, z) => {
    const v = viewer.camera.position.clone().set(x, y, z).project(viewer.camera);
    const r = viewer.renderer.domElement.getBoundingClientRect();
    return { x: r.left + ((v.x + 1) / 2) * r.width, y: r.top + ((1 - v.y) / 2) * r.height };
  },
  target: () => viewer.controls.target.toArray(),
  scale: () => viewer.scale,
  // the brush ring: { radius, visible, mirrors } (mirrors: images shown under symmetry)
  ring: () => ({
    radius: viewer.ringState ? viewer.ringState.radius : 0,
    visible: viewer.ring.visible,
    mirrors: viewer.mirrorRings.filter((m) => m.visible).length,
  }),
  brushRadius: () => panel.radius,
  strokes: () => stroker.strokes,
  lastBrush: () => stroker.lastBrush,
  cameraDistance: () => viewer.camera.position.distanceTo(viewer.controls.target),
  // the unit vector from the orbit target to the camera (the view's orientation)
  cameraDirection: () => viewer.camera.position.clone().sub(viewer.controls.target).normalize().toArray(),
  // the people list: [{ id, name, doing, me }], and others' cursors: [{ id, radius, label }]
  people: () => people.rows,
  cursors: () => [...viewer.cursors.entries()].map(([id, c]) => ({ id, radius: c.radius, label: c.el.textContent })),
  banner: () => ($('#banner').hidden ? '' : $('#banner').textContent),
  lastDownload: () => lastDownload,
};
