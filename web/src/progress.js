// The loading indicator over the model while a session's snapshot arrives and decodes:
// "receiving N faces…" from Joined until the snapshot is in, then "decoding k / n chunks"
// with a bar while the decode worker answers, gone once the whole snapshot is drawn.
//
//   const progress = new Progress(stage);
//   progress.receiving(faces); progress.decoding(decoded, total); progress.done();

import './progress.css';

// note: one formatter (toLocaleString makes one per call)
const COUNT = new Intl.NumberFormat('en');

export class Progress {
  constructor(container) {
    this.el = document.createElement('div');
    this.el.id = 'load-progress';
    this.el.hidden = true;
    this.text = document.createElement('span');
    this.bar = document.createElement('progress');
    this.bar.max = 1;
    this.el.append(this.text, this.bar);
    container.append(this.el);
    this.steps = 0;  // decoding() calls (the test reads it)
  }

  receiving(faces) {
    this.el.hidden = false;
    this.text.textContent = `receiving the session (${COUNT.format(faces)} faces)…`;
    this.bar.removeAttribute('value');  // indeterminate: one WebSocket message has no progress
  }

  decoding(decoded, total) {
    this.steps += 1;
    this.el.hidden = false;
    this.text.textContent = `decoding ${COUNT.format(decoded)} / ${COUNT.format(total)} chunks`;
    this.bar.value = total ? decoded / total : 1;
  }

  done() {
    this.el.hidden = true;
  }

  get shown() { return !this.el.hidden; }
}
