// The browser client of sculpt-server (docs/web.md): the create form and the sessions made
// in this browser, and with ?session=ID&key=KEY the live session: replica, viewer, brush,
// status overlay, share links. A viewer key's page is read-only.

import './style.css';
import { BrushPanel, Stroker } from './brush.js';
import { loadDecoder } from './draco.js';
import { Replica } from './replica.js';
import { Connection, num } from './net.js';
import { Viewer } from './viewer.js';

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
const nameInput = $('#display-name');
nameInput.value = displayName();
nameInput.addEventListener('change', () => {
  const v = clampName(nameInput.value.trim());
  if (v) localStorage.setItem('sculpt.name', v);
});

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

$('#create-form').addEventListener('submit', async (e) => {
  e.preventDefault();
  const name = $('#new-name').value.trim() || 'untitled';
  const primitive = $('#new-primitive').value;
  const button = $('#create-button');
  button.disabled = true;
  try {
    const info = await api('POST', { name, base: { primitive } });
    remember(info);
    location.href = link(info.session_id, info.editor_key);
  } catch (err) {
    toast(`cannot create the session: ${err.message}`);
    button.disabled = false;
  }
});

// the share links of a session this browser created (it alone knows both keys)
function showShareLinks() {
  const mine = mySessions().find((s) => s.id === sessionId);
  if (!mine || !mine.editorKey || !mine.viewerKey) return;
  $('#editor-link').value = link(sessionId, mine.editorKey);
  $('#viewer-link').value = link(sessionId, mine.viewerKey);
  $('#share').hidden = false;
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
const panel = new BrushPanel($('#brush'), () => {});
let net = null;
let replica = null;
let ownId = 0;
let readOnly = false;  // joined with the viewer key (Joined.participant_id 0)
let framed = false;
let lastError = '';
const dabSent = new Map();  // Dab.client_seq -> send time (ms)
let latencyMs = NaN;

const stroker = new Stroker({
  viewer, panel, net: () => (readOnly ? null : net),
  onDab: (seq) => {
    dabSent.set(seq, performance.now());
    if (dabSent.size > 4096) dabSent.delete(dabSent.keys().next().value);
  },
});

function setState(state, detail) {
  const el = $('#state');
  el.textContent = state;
  el.dataset.state = state;
  const banner = $('#banner');
  if (state === 'reconnecting' || state === 'closed') {
    banner.textContent = state === 'closed'
      ? `Disconnected: ${detail}`
      : `Connection lost: ${detail}`;
    banner.hidden = false;
    banner.dataset.state = state;
  } else {
    banner.hidden = true;
  }
  if (detail) lastError = detail;
}

function onMessage(m) {
  switch (m.message) {
    case 'joined':
      ownId = m.joined.participantId;
      // note: the server decides what the key opens; id 0 is a viewer, whose events it refuses
      readOnly = ownId === 0;
      document.body.classList.toggle('read-only', readOnly);
      $('#read-only').hidden = !readOnly;
      $('#session-name').textContent = m.joined.session ? m.joined.session.name : sessionId;
      document.title = `${$('#session-name').textContent} · sculpt`;
      break;
    case 'snapshot':
      replica.applySnapshot(m.snapshot);
      if (!framed) {
        viewer.frame(m.snapshot.grid || {});
        panel.setScale(viewer.scale);
        framed = true;
      }
      break;
    case 'delta': {
      replica.applyDelta(m.delta);
      const now = performance.now();
      for (const d of m.delta.dabs) {
        const seq = num(d);
        const t = dabSent.get(seq);
        if (t === undefined) continue;
        dabSent.delete(seq);
        const ms = now - t;
        latencyMs = Number.isNaN(latencyMs) ? ms : latencyMs * 0.8 + ms * 0.2;
      }
      break;
    }
    case 'presence':
      viewer.setPresence(m.presence.participants, ownId);
      $('#participants').textContent = String(m.presence.participants.length);
      showBusy(!!m.presence.serverBusy, m.presence.lagMs || 0);
      break;
    case 'error':
      lastError = m.error.message;
      toast(`refused: ${m.error.message}`);
      break;
    default:
      break;
  }
}

async function join() {
  $('#session-name').textContent = sessionId;
  setState('loading', '');
  let decoder;
  try {
    decoder = await loadDecoder();
  } catch (err) {
    setState('closed', `cannot load the Draco decoder: ${err.message}`);
    return;
  }
  replica = new Replica(decoder, {
    onAdd: (id, geometry) => viewer.setChunk(id, geometry),
    onRemove: (id) => viewer.removeChunk(id),
    onReset: () => {},
  });
  net = new Connection({
    sessionId,
    key: linkKey,
    displayName: clampName(nameInput.value.trim()) || 'guest',
    resumeSeq: () => (replica ? replica.seq : 0),
    onMessage,
    onState: setState,
  });
  net.connect();
}

if (sessionId) {
  document.body.classList.add('in-session');
  showShareLinks();
  join();
} else {
  document.body.classList.add('no-session');
  setState('no session', '');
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
  }
});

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
  drawn: () => viewer.frames > 0 && !viewer.dirty,  // the newest change is on the canvas
  // screen position of a world point (for aiming a drag)
  project: (x, y, z) => {
    const v = viewer.camera.position.clone().set(x, y, z).project(viewer.camera);
    const r = viewer.renderer.domElement.getBoundingClientRect();
    return { x: r.left + ((v.x + 1) / 2) * r.width, y: r.top + ((1 - v.y) / 2) * r.height };
  },
  target: () => viewer.controls.target.toArray(),
  scale: () => viewer.scale,
};
