#!/usr/bin/env node
// Writes tests/data/standard.jsonl, the standard benchmark scenario of `sculpt-server replay`
// (docs/stroke-files.md): one Draw stroke (radius 0.1, strength 0.5, pressure 1, constant
// detail 0.01, no symmetry) of 128 dabs on the unit sphere along the great circle in the
// xz-plane, centred on (0, 0, 1), 0.02 rad apart: angle a_i = (i - 63.5) * 0.02 for
// i = 0..127 (the arc spans +-1.27 rad), position (sin a, 0, cos a), normal = position.
//
//   node scripts/make-standard-stroke.mjs [OUT]    (default: tests/data/standard.jsonl)
//
// No npm dependencies. The output is deterministic: numbers are rounded to 9 significant
// digits (a float round-trips) and printed as the shortest decimal of that rounding.
import { writeFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const kDabs = 128;
const kSpacingRad = 0.02;

const root = join(dirname(fileURLToPath(import.meta.url)), '..');
const out = process.argv[2] ?? join(root, 'tests', 'data', 'standard.jsonl');

// 9 significant digits, no "-0"
const num = (v) => {
  const r = Number(v.toPrecision(9));
  return Object.is(r, -0) ? 0 : r;
};
const vec = (x, y, z) => ({ x: num(x), y: num(y), z: num(z) });

const lines = [];
lines.push({
  begin: {
    brush: {
      tool: 'BRUSH_TOOL_DRAW',
      radius: 0.1,
      strength: 0.5,
      detailMode: 'DETAIL_MODE_CONSTANT',
      detailSize: 0.01,
    },
  },
});
for (let i = 0; i < kDabs; ++i) {
  const a = (i - (kDabs - 1) / 2) * kSpacingRad;
  const p = vec(Math.sin(a), 0, Math.cos(a));
  lines.push({ dab: { point: { position: p, normal: p }, pressure: 1 } });
}
lines.push({ end: {} });

writeFileSync(out, lines.map((l) => JSON.stringify(l)).join('\n') + '\n');
console.log(`make-standard-stroke: ${out}: ${lines.length} events, ${kDabs} dabs`);
