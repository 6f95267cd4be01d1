// The WebSocket to sculpt-server (`/ws?session=ID`, docs/web.md): the messages of the gRPC
// Join stream, one serialized protobuf per binary message. The session id in the URL is the
// key a proxy routes by (docs/cluster.md, "Routing"). Reconnects with backoff (100 ms doubling
// to 2 s, +-20 % jitter, for as long as the page is open), resuming from the newest seq the
// page applied (Hello.resume_after_seq): after a replica stops or dies the proxy sends the
// retry to the session's replica now. Browsers answer the server's pings themselves.
//
//   const net = new Connection({ sessionId, key, displayName, resumeSeq: () => replica.seq,
//                                onMessage: (m) => ..., onState: (state, detail) => ... });
//   net.connect();
//   net.send({ event: { dab: {...} } });      // a ClientMessage; returns its client_seq
//   net.dispose();
//
// States: 'connecting', 'connected' (after Joined), 'reconnecting' (detail: why, and when
// the next try is), 'closed' (detail: why; no retry: the server refused us for a reason a
// retry cannot fix, e.g. an unknown session or a missing or wrong key).
//
// The session key (the link's ?key=) travels in Hello.key: a browser cannot set the
// x-sculpt-key header a gRPC client sends.

import { sculpt } from '../gen/sculpt.js';

export const pb = sculpt.v1;

// WebSocket close codes after which trying again cannot help (docs/web.md)
const FINAL_CODES = new Set([1003, 1008, 1009]);
const FIRST_BACKOFF_MS = 100;
const MAX_BACKOFF_MS = 2000;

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
  constructor({ sessionId, key, displayName, resumeSeq, onMessage, onState }) {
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
    // the undo identity the server gave the first Joined, sent in every later Hello so
    // that a reconnect keeps undoing this page's own strokes (docs/server.md, "Undo")
    this.author = '';
    // bytes received, for bytes/s
    this.bytesIn = 0;
    this.bytesOut = 0;
  }

  url() {
    const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
    return `${scheme}//${location.host}/ws?session=${encodeURIComponent(this.sessionId)}`;
  }

  connect() {
    if (this.disposed) return;
    clearTimeout(this.timer);
    this.setState('connecting', this.attempt ? `attempt ${this.attempt + 1}` : '');
    const ws = new WebSocket(this.url());
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    this.joined = false;
    let opened = false;
    ws.onopen = () => {
      opened = true;
      const hello = {
        hello: { sessionId: this.sessionId, displayName: this.displayName, key: this.key },
      };
      const resume = this.resumeSeq();
      if (resume > 0) hello.hello.resumeAfterSeq = resume;
      if (this.author) hello.hello.author = this.author;
      this.sendRaw(hello);
    };
    ws.onmessage = (e) => {
      if (!(e.data instanceof ArrayBuffer)) return;
      this.bytesIn += e.data.byteLength;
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
        this.setState('connected', '');
      }
      this.onMessage(msg);
    };
    ws.onclose = (e) => {
      if (this.ws !== ws) return;
      this.ws = null;
      const reason = e.reason || (opened ? closeText(e.code) : 'cannot reach the server');
      if (this.disposed) return;
      if (FINAL_CODES.has(e.code)) {
        this.setState('closed', `${reason} (WebSocket ${e.code})`);
        return;
      }
      const delay = backoffMs(this.attempt);
      this.attempt += 1;
      this.setState('reconnecting', `${reason} (WebSocket ${e.code}); retrying in ${(delay / 1000).toFixed(1)} s`);
      this.timer = setTimeout(() => this.connect(), delay);
    };
  }

  get connected() {
    return this.state === 'connected' && this.ws && this.ws.readyState === WebSocket.OPEN;
  }

  // Sends a ClientMessage (plain object in protobufjs field names) with the next client_seq
  // unless it has one (takeClientSeq()); returns it, or 0 when not connected (the message
  // is dropped: a stroke does not survive a reconnect).
  send(message) {
    if (!this.connected) return 0;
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

  setState(state, detail) {
    this.state = state;
    this.onState(state, detail);
  }

  dispose() {
    this.disposed = true;
    clearTimeout(this.timer);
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
