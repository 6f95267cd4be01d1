// What a connection's end means, in the words of the person at the page (docs/web.md,
// "Words, not codes"): the server's close reason is "<gRPC code> <NAME>: <message>"
// (server/net/status.h); the page says what happened and what to do, never the numbers.
//
//   explain(1008, '5 NOT_FOUND: no session ...') ->
//     { text: 'This session no longer exists ...', final: true }

// the gRPC status name at the start of a close reason ("5 NOT_FOUND: ..." -> "NOT_FOUND")
function statusName(reason) {
  const m = /^\d+ ([A-Z_]+)(?::|$)/.exec(reason || '');
  return m ? m[1] : '';
}

// The server's own message without its code, for the detail line ("no session 'x'").
export function serverMessage(reason) {
  return (reason || '').replace(/^\d+ [A-Z_]+: ?/, '');
}

// A WebSocket close (code, reason) -> { text, final }: the sentence the banner shows, and
// whether a retry can help (false: the page stops and says what to do instead).
export function explain(code, reason, opened) {
  switch (statusName(reason)) {
    case 'UNAUTHENTICATED':
      return { final: true, text: 'This link has no key: ask whoever shared the session for its editor or viewer link.' };
    case 'PERMISSION_DENIED':
      return { final: true, text: "This link's key is wrong: ask for a new link." };
    case 'NOT_FOUND':
      return { final: true, text: 'This session no longer exists: it was deleted, or the link is mistyped.' };
    case 'UNAVAILABLE':
      return { final: false, text: 'The server is restarting or moving this session: reconnecting…' };
    case 'RESOURCE_EXHAUSTED':
      return { final: code !== 1013, text: 'The server is full or busy and refused this page.' };
    case 'INVALID_ARGUMENT':
      return { final: true, text: 'The server refused this page (a bad link or name).' };
    case 'INTERNAL':
      return { final: false, text: 'The server had a problem with this session: reconnecting…' };
    default:
      break;
  }
  if (code === 1009) return { final: true, text: 'The page sent the server a message too big for it.' };
  if (!opened) return { final: false, text: 'Cannot reach the server: is it running? Retrying…' };
  return { final: false, text: 'The connection to the server was lost: reconnecting…' };
}
