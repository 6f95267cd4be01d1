// The WebSocket to sculpt-server (`/ws?session=ID`, docs/web.md): the messages of the gRPC
// Join stream, one serialized protobuf per binary message. The session id in the URL is the
// key a proxy routes by (docs/cluster.md, "Routing"). Reconnects with backoff (100 ms doubling
// to 2 s, +-20 % jitter, for as long as the page is open), resuming from the newest seq the
// page applied (Hello.resume_after_seq): after a replica stops or dies the proxy sends the
// retry to the session's replica now. Browsers answer the server's pings themselves.
//
//   const net = new Connection({ sessionId, key, author, displayName, resumeSeq: () => replica.seq,
//                                onMessage: (m) => ..., onState: (state, detail) => ... });
//   net.connect();
//   net.send({ event: { dab: {...} } });      // a ClientMessage; returns its client_seq
//   net.dispose();
//
// States: 'connecting', 'connected' (after Joined), 'stalled' (connected, but nothing came
// for STALL_MS although the server writes a KeepAlive every KEEPALIVE_MS of silence: it
// stopped answering; back to 'connected' with its next message), 'reconnecting' (why, and
// when the next try is), 'closed' (why; no retry: the server refused us for a reason a retry
// cannot fix, e.g. an unknown session or a missing or wrong key).
//
// onState(state, { text, reason, retryMs }): `text` says it in words (words.js), `reason`
// is the server's close reason as sent ("5 NOT_FOUND: no session 'x'"), for the details.
//
// The session key (the link's ?key=) travels in Hello.key: a browser cannot set the
// x-sculpt-key header a gRPC client sends.

import { sculpt } from '../gen/sculpt.js';
import { explain } from './words.js';

export const pb = sculpt.v1;

// WebSocket close codes after which trying again cannot help (docs/web.md)
const FINAL_CODES = new Set([1003, 1008, 1009]);
const FIRST_BACKOFF_MS = 100;
const MAX_BACKOFF_MS = 2000;
// Hello.keepalive_ms: the server writes a KeepAlive after this much silence (at most 1.5x
// it between two messages), so STALL_MS without any message means it stopped answering
export const KEEPALIVE_MS = 750;
export const STALL_MS = 2000;
const STALL_CHECK_MS = 250;

// The wait before retry number `attempt` (0-based); the jitter keeps the pages of a replica
// that went away from all coming back in the same millisecond.
function backoffMs(attempt) {
  const base = Math.min(MAX_BACKOFF_MS, FIRST_BACKOFF_MS * 2 ** Math.min(attempt, 16));
  return Math.round(base * (0.8 + 0.4 * Math.random()));
}

// uint64 fields decode as numbers or, when long.js is present, as Long objects
export function num(v) {
  if (v == null) return 0;
  if (typeof v === 'number') return v;
  if (typeof v.toNumber === 'function') return v.toNumber();
  return Number(v);
}

export class Connection {
  constructor({ sessionId, key, author, displayName, resumeSeq, onMessage, onState }) {
    this.sessionId = sessionId;
    this.key = key || '';
    this.displayName = displayName;
    this.resumeSeq = resumeSeq;
    this.onMessage = onMessage;
    this.onState = onState;
    this.ws = null;
    this.state = 'idle';
    this.attempt = 0;
    this.timer = null;
    this.disposed = false;
    this.nextClientSeq = 1;
    // the undo identity (Hello.author): `author` (kept by the page across reloads) or the
    // one the server gave the first Joined, sent in every later Hello so that a reconnect
    // keeps undoing this page's own strokes (docs/server.md, "Undo")
    this.author = author || '';
    // bytes received, for bytes/s
    this.bytesIn = 0;
    this.bytesOut = 0;
    this.lastMessageMs = 0;  // performance.now() of the newest message
    this.lastCheckMs = 0;
    this.stallTimer = setInterval(() => this.checkStall(), STALL_CHECK_MS);
  }

  checkStall() {
    const now = performance.now();
    const late = now - this.lastCheckMs > 2 * STALL_CHECK_MS;
    this.lastCheckMs = now;
    // note: a check that comes late had the main thread busy (a long frame): messages that
    // arrived meanwhile may still wait in the queue behind it, so it judges nothing
    if (late) return;
    if (this.state === 'connected' && now - this.lastMessageMs > STALL_MS) {
      this.setState('stalled', {
        text: `The server has not answered for ${(STALL_MS / 1000).toFixed(0)} s: sculpting is paused until it does.`,
      });
    }
  }

  url() {
    const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
    return `${scheme}//${location.host}/ws?session=${encodeURIComponent(this.sessionId)}`;
  }

  connect() {
    if (this.disposed) return;
    clearTimeout(this.timer);
    this.setState('connecting', { text: this.attempt ? `connecting (attempt ${this.attempt + 1})…` : 'connecting…' });
    const ws = new WebSocket(this.url());
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    this.joined = false;
    let opened = false;
    ws.onopen = () => {
      opened = true;
      const hello = {
        hello: {
          sessionId: this.sessionId, displayName: this.displayName, key: this.key, keepaliveMs: KEEPALIVE_MS,
        },
      };
      const resume = this.resumeSeq();
      if (resume > 0) hello.hello.resumeAfterSeq = resume;
      if (this.author) hello.hello.author = this.author;
      this.sendRaw(hello);
    };
    ws.onmessage = (e) => {
      if (!(e.data instanceof ArrayBuffer)) return;
      this.receivedAt = performance.now();  // of the newest message, before decoding it
      this.bytesIn += e.data.byteLength;
      this.lastMessageMs = performance.now();
      if (this.state === 'stalled') this.setState('connected', { text: '' });
      let msg;
      try {
        msg = pb.ServerMessage.decode(new Uint8Array(e.data));
      } catch (err) {
        console.error('bad ServerMessage', err);
        return;
      }
      if (msg.message === 'joined') {
        this.joined = true;
        this.author = msg.joined.author || this.author;
        this.attempt = 0;
        this.setState('connected', { text: '' });
      }
      this.onMessage(msg);
    };
    ws.onclose = (e) => {
      if (this.ws !== ws) return;
      this.ws = null;
      if (this.disposed) return;
      const said = explain(e.code, e.reason, opened);
      const reason = e.reason || (opened ? closeText(e.code) : 'cannot reach the server');
      if (said.final || FINAL_CODES.has(e.code)) {
        this.setState('closed', { text: said.text, reason });
        return;
      }
      const delay = backoffMs(this.attempt);
      this.attempt += 1;
      this.setState('reconnecting', { text: said.text, reason, retryMs: delay });
      this.timer = setTimeout(() => this.connect(), delay);
    };
  }

  get connected() {
    return this.state === 'connected' && this.ws && this.ws.readyState === WebSocket.OPEN;
  }

  // Joined and the socket open, stalled or not: what was sent still arrives once the server
  // answers again (a stroke's end must, or its stroke stays open there).
  get open() {
    return (this.state === 'connected' || this.state === 'stalled') && this.ws && this.ws.readyState === WebSocket.OPEN;
  }

  // Sends a ClientMessage (plain object in protobufjs field names) with the next client_seq
  // unless it has one (takeClientSeq()); returns it, or 0 when the socket is not open (the
  // message is dropped: a stroke does not survive a reconnect). Callers that start a stroke
  // check `connected` first: no stroke starts while the server is stalled.
  send(message) {
    if (!this.open) return 0;
    const seq = message.clientSeq || this.nextClientSeq++;
    this.sendRaw({ ...message, clientSeq: seq });
    return seq;
  }

  sendRaw(message) {
    // note: the static encoder takes plain objects (protobufjs camelCase field names)
    const bytes = pb.ClientMessage.encode(message).finish();
    this.bytesOut += bytes.byteLength;
    this.ws.send(bytes);
  }

  // a fresh client_seq for a dab (Dab.client_seq) without sending anything
  takeClientSeq() {
    return this.nextClientSeq++;
  }

  setState(state, info) {
    this.state = state;
    this.onState(state, info);
  }

  dispose() {
    this.disposed = true;
    clearTimeout(this.timer);
    clearInterval(this.stallTimer);
    if (this.ws) this.ws.close(1000, 'page closed');
    this.ws = null;
  }
}

function closeText(code) {
  switch (code) {
    case 1000: return 'closed';
    case 1001: return 'server going away';
    case 1006: return 'connection lost';
    default: return 'connection closed';
  }
}
