// The people of the session (docs/web.md, "People"): one row per participant of the newest
// Presence, with the colour of their cursor, "name #id" (names are not identities: the
// server's participant id tells two "ada"s apart) and what they are doing: sculpting with a
// tool (their open stroke, from the server), here (joined, not stroking); then how many
// watch through a viewer link. The page's own row says "you".

import { TOOLS } from './brush.js';

const TOOL_NAMES = new Map(TOOLS.map(([name, value]) => [value, name]));

// The colour of participant `id`, as its cursor and ring show it (golden-ratio hues).
export function participantHue(id) {
  return (id * 0.61803) % 1;
}
export function participantCss(id) {
  return `hsl(${Math.round(participantHue(id) * 360)}, 70%, 60%)`;
}

// What a Participant is doing, in words.
export function doing(p) {
  if (p.strokingTool) return `sculpting with ${TOOL_NAMES.get(p.strokingTool) || 'a brush'}`;
  return 'idle';
}

export class People {
  constructor(list) {
    this.list = list;
    this.rows = [];  // [{ id, name, doing }] of the newest render, for the test hook
  }

  update(presence, ownId) {
    const items = [];
    this.rows = [];
    for (const p of presence.participants) {
      const me = p.participantId === ownId;
      const row = { id: p.participantId, name: p.displayName, doing: doing(p), me };
      this.rows.push(row);
      const li = document.createElement('li');
      const dot = document.createElement('span');
      dot.className = 'dot';
      dot.style.background = participantCss(p.participantId);
      const who = document.createElement('span');
      who.className = 'who';
      who.textContent = `${p.displayName} #${p.participantId}${me ? ' (you)' : ''}`;
      const what = document.createElement('span');
      what.className = 'what';
      what.textContent = row.doing;
      li.append(dot, who, what);
      items.push(li);
    }
    if (presence.viewers > 0) {
      const li = document.createElement('li');
      li.className = 'viewers';
      li.textContent = presence.viewers === 1 ? '1 person watching (viewer link)' : `${presence.viewers} people watching (viewer link)`;
      items.push(li);
    }
    this.list.replaceChildren(...items);
  }
}
