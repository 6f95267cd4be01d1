#!/usr/bin/env python3
"""Brush-shape benchmark: do the brushes make the shapes a sculptor asked for?

    bench/brush_shapes.py [--server PATH] [--only SUBSTRING] [--keep DIR] [--json FILE]
                          [--list] [--timeout S] [--blender] [--blender-matched]
                          [--blender-bin PATH] [--blender-threads N] [--blender-max-gb G]
                          [--blender-dabs-per-call N] [--blender-timeout S]

Generates stroke files (JSON Lines of sculpt.v1.StrokeEvent, docs/stroke-files.md) for a
table of cases into a temporary folder, runs `sculpt-server replay --base SPEC --strokes FILE
--out OUT.obj --stats` on each and prints Markdown tables of the surface measures of the
report (docs/benchmarks.md, "Brush shapes", says what each column means):

  (a) draw/...   Draw on icosphere:3 (a great-circle arc) and on plane (a straight line),
                 radius 0.1, radius/detail 5, 10, 20, 50, 100, strength 0.1, 0.5, 1.0;
                 61 dabs 0.02 (0.2 radius) apart, a stroke of 1.2 units.
  (b) tool/...   Pinch, Crease, Flatten, Clay, Inflate, Smooth (and Draw for reference), each
                 also inverted, on icosphere:3 along the standard stroke (128 dabs, radius 0.1,
                 strength 0.5, detail 0.01).
  (c) drag/...   Grab: 2 radii in one dab, 7 radii over 40 dabs; Snake Hook: 1.6 units
                 straight out of the sphere over 64 dabs. The pull reached is read from the
                 output OBJ.

--blender also runs bench/blender_dyntopo.py in Blender (under xvfb-run when there is no
$DISPLAY; Blender 3.4.1 cannot sculpt in background mode) on the Draw and drag cases and
adds its faces, height (or pull reach), whole-mesh bends over 30 degrees (computed here
from its OBJ, with the engine's definition) and ms per dab beside ours; --blender-matched
runs its Draw again at the strength that displaces as far as ours (sqrt(0.1 s)).

Python 3 standard library only.
"""

import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from array import array

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_SERVER = os.path.join(ROOT, "build", "release", "server", "sculpt-server")
BLENDER_SCRIPT = os.path.join(ROOT, "bench", "blender_dyntopo.py")

RADIUS = 0.1
SPACING = 0.2 * RADIUS          # dab spacing along the stroke (world units)
STROKE_LENGTH = 1.2             # world units (radians on the unit sphere)
RATIOS = (5, 10, 20, 50, 100)   # radius / detail
STRENGTHS = (0.1, 0.5, 1.0)
MAX_FACES = 2_000_000           # skip a cell whose estimated face count is above this
# Faces per unit area of a region refined to detail d: 46,682 at d = 0.01 on the standard
# stroke (docs/benchmarks.md), i.e. about 4.67 / d^2.
DENSITY_K = 4.67
COS30 = math.cos(math.radians(30.0))
# Blender's Dyntopo makes about 1.4-1.5x our faces at the same detail (50k vs 35k on the
# standard stroke, 590k vs 390k at radius/detail 50): its runs are skipped past MAX_FACES too.
BLENDER_FACES_FACTOR = 1.5


# ---------------------------------------------------------------- stroke files

def num(v):
    """9 significant digits (a float round-trips), integers without '.0', no -0 (as
    scripts/make-standard-stroke.mjs)."""
    r = float(f"{v:.9g}")
    if r == 0.0:
        return 0
    if r == int(r) and abs(r) < 1e15:
        return int(r)
    return r


def vec(p):
    return {"x": num(p[0]), "y": num(p[1]), "z": num(p[2])}


def begin(tool, radius, strength, detail, invert=False):
    brush = {"tool": "BRUSH_TOOL_" + tool, "radius": num(radius), "strength": num(strength)}
    if invert:
        brush["invert"] = True
    brush["detailMode"] = "DETAIL_MODE_CONSTANT"
    brush["detailSize"] = num(detail)
    return {"begin": {"brush": brush}}


def dab(p, n):
    return {"dab": {"point": {"position": vec(p), "normal": vec(n)}, "pressure": 1}}


END = {"end": {}}


def write_jsonl(path, events):
    with open(path, "w", encoding="utf-8") as f:
        for e in events:
            f.write(json.dumps(e, separators=(",", ":")) + "\n")


def arc_dabs(n, spacing):
    """n dabs on the unit sphere along the great circle in the xz-plane, centred on
    (0, 0, 1), `spacing` rad apart; normal = position."""
    out = []
    for i in range(n):
        a = (i - (n - 1) / 2) * spacing
        p = (math.sin(a), 0.0, math.cos(a))
        out.append(dab(p, p))
    return out


def line_dabs(n, spacing):
    """n dabs on the z = 0 plane along the x axis, centred on the origin; normal +z."""
    return [dab(((i - (n - 1) / 2) * spacing, 0.0, 0.0), (0.0, 0.0, 1.0)) for i in range(n)]


# ---------------------------------------------------------------- cases

def make_cases():
    cases = []
    n_line = int(round(STROKE_LENGTH / SPACING)) + 1  # 61 dabs, 1.2 units
    for base, blender_base, dabs_of in (("icosphere:3", "icosphere3", arc_dabs),
                                        ("plane", "plane", line_dabs)):
        short = "sphere" if base.startswith("icosphere") else "plane"
        for ratio in RATIOS:
            detail = RADIUS / ratio
            area = 2 * RADIUS * STROKE_LENGTH + math.pi * RADIUS ** 2
            est = int(DENSITY_K / detail ** 2 * area * 1.3) + (1280 if short == "sphere" else 2048)
            for s in STRENGTHS:
                cases.append({
                    "name": f"draw/{short}/r{ratio}/s{s:g}", "group": "draw", "base": base,
                    "blender_base": blender_base, "surface": short,
                    "events": [begin("DRAW", RADIUS, s, detail)] + dabs_of(n_line, SPACING) + [END],
                    "radius": RADIUS, "detail": detail, "ratio": ratio, "strength": s,
                    "estimated_faces": est,
                })
    std = arc_dabs(128, 0.02)  # the standard stroke (tests/data/standard.jsonl)
    for tool in ("DRAW", "PINCH", "CREASE", "FLATTEN", "CLAY", "INFLATE", "SMOOTH"):
        for inv in (False, True):
            cases.append({
                "name": f"tool/{tool.lower()}{'/invert' if inv else ''}", "group": "tool",
                "base": "icosphere:3", "blender_base": "icosphere3", "surface": "sphere",
                "events": [begin(tool, 0.1, 0.5, 0.01, invert=inv)] + std + [END],
                "radius": 0.1, "detail": 0.01, "strength": 0.5,
            })
    p0, n0, tangent = (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)

    def along(d, t):
        return tuple(p0[k] + d[k] * t for k in range(3))

    for base, tag in (("icosphere:3", ""), ("icosphere:6", "/ico6")):
        common = {"group": "drag", "base": base, "surface": "sphere",
                  "blender_base": base.replace(":", ""),
                  "radius": 0.1, "detail": 0.01, "strength": 1.0}
        cases.append(dict(common, name=f"drag/grab/2r-1dab{tag}",
                          events=[begin("GRAB", 0.1, 1.0, 0.01), dab(p0, n0),
                                  dab(along(tangent, 0.2), n0), END],
                          pull={"origin": p0, "dir": tangent, "length": 0.2, "kind": "tangent"}))
        cases.append(dict(common, name=f"drag/grab/7r-40dabs{tag}",
                          events=[begin("GRAB", 0.1, 1.0, 0.01)]
                          + [dab(along(tangent, 0.7 * i / 39), n0) for i in range(40)] + [END],
                          pull={"origin": p0, "dir": tangent, "length": 0.7, "kind": "tangent"}))
    for s in (1.0, 0.25):
        cases.append({
            "name": f"drag/snake_hook/1.6-64dabs/s{s:g}", "group": "drag", "base": "icosphere:3",
            "blender_base": "icosphere3", "surface": "sphere",
            "events": [begin("SNAKE_HOOK", 0.1, s, 0.01)]
                      + [dab(along(n0, 1.6 * i / 63), n0) for i in range(64)] + [END],
            "radius": 0.1, "detail": 0.01, "strength": s,
            "pull": {"origin": p0, "dir": n0, "length": 1.6, "kind": "normal"},
        })
    return cases


# ---------------------------------------------------------------- OBJ measures

def read_obj(path):
    """Positions (flat array of doubles) and triangles (flat array of 0-based indices);
    polygons are fanned."""
    xyz, tri = array("d"), array("l")
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("v "):
                _, x, y, z = line.split()[:4]
                xyz.extend((float(x), float(y), float(z)))
            elif line.startswith("f "):
                idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
                for k in range(1, len(idx) - 1):
                    tri.extend((idx[0], idx[k], idx[k + 1]))
    return xyz, tri


def shape_measures(xyz, surface):
    """Height of the sculpted shape: farthest distance from the centre minus 1 (sphere),
    largest |z| (plane)."""
    if surface == "sphere":
        m = 0.0
        for i in range(0, len(xyz), 3):
            r2 = xyz[i] * xyz[i] + xyz[i + 1] * xyz[i + 1] + xyz[i + 2] * xyz[i + 2]
            if r2 > m:
                m = r2
        return {"height": math.sqrt(m) - 1.0}
    return {"height": max((abs(xyz[i]) for i in range(2, len(xyz), 3)), default=0.0)}


def pull_measures(xyz, pull):
    """Grab / Snake Hook from the unit sphere's point p0: h = the farthest distance of a
    vertex from the sphere centre minus 1 (the tip's height over the sphere). `reach` is the
    drag length that height stands for: h itself for a pull along the normal (Snake Hook);
    sqrt((1 + h)^2 - 1) for a drag of length a along the tangent at p0 (Grab), whose tip
    would be at distance sqrt(1 + a^2) from the centre."""
    far2 = 0.0
    for i in range(0, len(xyz), 3):
        r2 = xyz[i] * xyz[i] + xyz[i + 1] * xyz[i + 1] + xyz[i + 2] * xyz[i + 2]
        if r2 > far2:
            far2 = r2
    h = math.sqrt(far2) - 1.0
    a = pull["length"]
    if pull["kind"] == "tangent":
        ideal, reach = math.sqrt(1.0 + a * a) - 1.0, math.sqrt(max(0.0, (1.0 + h) ** 2 - 1.0))
    else:
        ideal, reach = a, h
    return {"pull_max_r_minus_1": h, "pull_ideal_r_minus_1": ideal, "pull_reach": reach,
            "pull_asked": a}


def bend_measures(xyz, tri):
    """Over the whole mesh, as the engine's whole_mesh object: interior edges (two
    non-degenerate faces) and those whose faces' unit normals differ by more than 30
    degrees. Edges with more than two faces are counted in `nonmanifold_edges`."""
    nf = len(tri) // 3
    nx, ny, nz = array("d", bytes(8 * nf)), array("d", bytes(8 * nf)), array("d", bytes(8 * nf))
    ok = bytearray(nf)
    for f in range(nf):
        a, b, c = 3 * tri[3 * f], 3 * tri[3 * f + 1], 3 * tri[3 * f + 2]
        ux, uy, uz = xyz[b] - xyz[a], xyz[b + 1] - xyz[a + 1], xyz[b + 2] - xyz[a + 2]
        vx, vy, vz = xyz[c] - xyz[a], xyz[c + 1] - xyz[a + 1], xyz[c + 2] - xyz[a + 2]
        cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        ln = math.sqrt(cx * cx + cy * cy + cz * cz)
        if ln > 0.0:
            nx[f], ny[f], nz[f], ok[f] = cx / ln, cy / ln, cz / ln, 1
    nv = len(xyz) // 3
    first, seen_twice = {}, set()
    interior = over30 = nonmanifold = 0
    max_bend = 0.0
    for f in range(nf):
        t = tri[3 * f: 3 * f + 3]
        for k in range(3):
            i, j = t[k], t[(k + 1) % 3]
            key = i * nv + j if i < j else j * nv + i
            g = first.pop(key, None)
            if g is None:
                if key in seen_twice:
                    nonmanifold += 1
                else:
                    first[key] = f
                continue
            seen_twice.add(key)
            if ok[f] and ok[g]:
                interior += 1
                dot = nx[f] * nx[g] + ny[f] * ny[g] + nz[f] * nz[g]
                if dot < COS30:
                    over30 += 1
                bend = math.degrees(math.acos(max(-1.0, min(1.0, dot))))
                if bend > max_bend:
                    max_bend = bend
    return {"faces": nf, "interior_edges": interior, "bends_over_30": over30,
            "max_bend_deg": max_bend, "nonmanifold_edges": nonmanifold}


# ---------------------------------------------------------------- runs

def run_ours(server, case, folder, timeout):
    name = case["name"].replace("/", "_")
    strokes = os.path.join(folder, name + ".jsonl")
    out = os.path.join(folder, name + ".obj")
    write_jsonl(strokes, case["events"])
    res = {"case": case["name"], "strokes": strokes}
    if case.get("estimated_faces", 0) > MAX_FACES:
        res["skipped"] = f"estimated {case['estimated_faces']:,} faces > {MAX_FACES:,}"
        return res
    cmd = [server, "replay", "--base", case["base"], "--strokes", strokes, "--out", out, "--stats"]
    t0 = time.monotonic()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        res["skipped"] = f"timeout after {timeout} s"
        return res
    res["seconds"] = time.monotonic() - t0
    if p.returncode != 0:
        res["error"] = f"exit {p.returncode}: {p.stderr.strip()[:300]}"
        return res
    rep = json.loads(p.stdout)
    res["report"] = rep
    res["obj"] = out
    return res


def blender_command(args, case, strokes, out, report):
    cmd = [args.blender_bin, "--factory-startup", "-t", str(args.blender_threads),
           "--python", BLENDER_SCRIPT, "--", "--base", case["blender_base"],
           "--strokes", strokes, "--out", out, "--json", report]
    if args.blender_dabs_per_call:
        cmd += ["--dabs-per-call", str(args.blender_dabs_per_call)]
    if not os.environ.get("DISPLAY"):
        if not shutil.which("xvfb-run"):
            raise SystemExit("--blender needs a display or xvfb-run (apt-get install -y xvfb)")
        cmd = ["xvfb-run", "-a", "-s", "-screen 0 1920x1080x24"] + cmd
    return cmd


def blender_matched_strength(s):
    """Blender 3.4's Draw moves the centre of a dab by radius * s_b^2 (brush_strength squares
    the strength), ours by kDrawDepth * radius * s = 0.1 * radius * s: equal when
    s_b = sqrt(0.1 s). s = 0.1 maps to itself (and the two bumps have the same height)."""
    return math.sqrt(0.1 * s)


def run_blender(args, case, res, folder, timeout, strength=None):
    name = case["name"].replace("/", "_") + (f".s{strength:.4g}" if strength else "")
    out = os.path.join(folder, name + ".blender.obj")
    rep_path = os.path.join(folder, name + ".blender.json")
    est = int(BLENDER_FACES_FACTOR * res["report"]["faces_after"])
    if est > MAX_FACES:
        return {"skipped": f"~{est:,} faces expected"}  # over MAX_FACES
    cmd = blender_command(args, case, res["strokes"], out, rep_path)
    if strength is not None:
        cmd += ["--strength", f"{strength:.6g}"]
    limit = int(args.blender_max_gb * 2 ** 30)

    def cap_memory():
        # Blender's Dyntopo can run away (23 GB at radius/detail 50, strength 1 on the plane
        # once, until the kernel's OOM killer stopped it): cap its address space instead
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    t0 = time.monotonic()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                           preexec_fn=cap_memory if limit > 0 else None)
    except subprocess.TimeoutExpired:
        return {"skipped": f"timeout after {timeout} s"}
    if p.returncode != 0 or not os.path.exists(rep_path):
        tail = (p.stderr.strip() or p.stdout.strip())[-400:]
        if "MemoryError" in tail or "alloc" in tail.lower() or p.returncode in (-6, -9, 134, 137):
            return {"error": f"exit {p.returncode} (over --blender-max-gb "
                             f"{args.blender_max_gb:g}?): {tail[-120:]}"}
        return {"error": f"exit {p.returncode}: {tail}"}
    with open(rep_path, encoding="utf-8") as f:
        b = json.load(f)
    b["seconds"] = time.monotonic() - t0
    xyz, tri = read_obj(out)
    b.update(shape_measures(xyz, case["surface"]))
    b["bends"] = bend_measures(xyz, tri)
    if "pull" in case:
        b["pull"] = pull_measures(xyz, case["pull"])
    del xyz, tri
    if not args.keep:
        os.remove(out)
    return b


# ---------------------------------------------------------------- tables

def fmt_int(v):
    return "-" if v is None else f"{v:,}"


def fmt_pct(v):
    if v is None:
        return "-"
    return "0" if v == 0 else (f"{v:.3f}" if v < 1 else f"{v:.2f}")


def fmt_f(v, digits=3):
    return "-" if v is None else f"{v:.{digits}f}"


def common_cells(res):
    rep = res.get("report")
    if rep is None:
        return None
    r, w = rep.get("stroked_region", {}), rep.get("whole_mesh", {})
    return [
        fmt_int(rep.get("faces_after")),
        f"{fmt_int(r.get('bends_over_30'))} / {fmt_int(r.get('bends_over_60'))} / "
        f"{fmt_int(r.get('bends_over_90'))}",
        fmt_int(w.get("bends_over_30")),
        f"{fmt_int(r.get('intersecting_pairs'))} / {fmt_int(w.get('intersecting_pairs'))}",
        f"{fmt_pct(r.get('min_angle_below_20_pct'))} / {fmt_pct(r.get('min_angle_below_10_pct'))}",
        f"{fmt_int(r.get('vertices_above_valence_9'))} / {fmt_int(w.get('vertices_above_valence_9'))}",
        fmt_f(r.get("max_incircle_ratio")),
        fmt_f(rep.get("ms_per_dab", {}).get("mean"), 2),
    ]


COMMON_HEAD = ["case", "faces after", "region bends >30 / >60 / >90", "whole bends >30",
               "intersecting region / whole", "<20° / <10° %", "valence>9 region / whole",
               "max incircle ratio", "ms/dab mean"]


def notes(res):
    out = []
    if "skipped" in res:
        out.append("skipped: " + res["skipped"])
    if "error" in res:
        out.append("error: " + res["error"])
    rep = res.get("report")
    if rep:
        if not rep.get("invariants", {}).get("ok", True):
            out.append(f"invariants: {rep['invariants'].get('n_problems')} problems")
        if rep.get("dabs_applied") != rep.get("dabs"):
            out.append(f"{rep.get('dabs_applied')} of {rep.get('dabs')} dabs applied")
        if rep.get("stroked_region", {}).get("within_detail") is False:
            out.append("not within detail")
        r = rep.get("stroked_region", {})
        obj = res.get("bends_from_obj")
        if obj and obj["bends_over_30"] != rep.get("whole_mesh", {}).get("bends_over_30"):
            out.append(f"bends >30 from the OBJ: {obj['bends_over_30']}")
        if r.get("max_bend_deg") is not None:
            out.append(f"max bend {r['max_bend_deg']:.0f}°")
    return "; ".join(out)


def table(head, rows):
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def render(results, with_blender):
    parts = []
    groups = [("draw", "(a) Draw, radius 0.1, 61 dabs 0.02 apart (1.2 units); rN = radius / detail, sS = strength"),
              ("tool", "(b) Other tools on icosphere:3, the standard stroke (128 dabs, radius 0.1, strength 0.5, detail 0.01)"),
              ("drag", "(c) Grab (strength 1, along +x) and Snake Hook (along +z) from (0, 0, 1), radius 0.1, detail 0.01; icosphere:3 unless /ico6 (icosphere:6)")]
    for group, title in groups:
        rs = [r for r in results if r["group"] == group]
        if not rs:
            continue
        head = list(COMMON_HEAD)
        if group == "draw":
            head += ["height"]
            if with_blender:
                head += ["Blender faces", "Blender height", "Blender whole bends >30",
                         "Blender ms/dab", "Blender at strength √(0.1 s): strength, height, faces, bends >30"]
        if group == "drag":
            head += ["tip: max r − 1 (ideal)", "reach / asked"]
            if with_blender:
                head += ["Blender faces, reach / asked, whole bends >30"]
        head += ["notes"]
        rows = []
        for r in rs:
            cells = common_cells(r) or ["-"] * (len(COMMON_HEAD) - 1)
            row = [r["case"]] + cells
            if group == "draw":
                row.append(fmt_f(r.get("height"), 4))
                if with_blender:
                    b = r.get("blender") or {}
                    if "bends" in b:
                        row += [fmt_int(b.get("faces_after")), fmt_f(b.get("height"), 4),
                                fmt_int(b["bends"]["bends_over_30"]),
                                fmt_f(b.get("ms_per_dab_mean"), 2)]
                    else:
                        row += ["-", "-", "-", b.get("skipped") or b.get("error", "-")[:80]]
                    m = r.get("blender_matched")
                    if m and "bends" in m:
                        row.append(f"{m['stroke_reports'][0]['strength']:.3f}, {m['height']:.4f}, "
                                   f"{m['faces_after']:,}, {m['bends']['bends_over_30']:,}")
                    elif m:
                        row.append(m.get("skipped") or m.get("error", "-")[:80])
                    else:
                        row.append("-" if "bends" not in b else "(same strength)")
            if group == "drag":
                p = r.get("pull")
                if p:
                    row += [f"{p['pull_max_r_minus_1']:.3f} ({p['pull_ideal_r_minus_1']:.3f})",
                            f"{p['pull_reach']:.3f} / {p['pull_asked']:.3f}"]
                else:
                    row += ["-", "-"]
                if with_blender:
                    b = r.get("blender")
                    if b and "pull" in b:
                        row.append(f"{b['faces_after']:,}, {b['pull']['pull_reach']:.3f} / "
                                   f"{b['pull']['pull_asked']:.3f}, {b['bends']['bends_over_30']:,}")
                    else:
                        row.append("-" if not b else (b.get("skipped") or b.get("error", "-")[:80]))
            row.append(notes(r))
            rows.append(row)
        parts.append(f"**{title}**\n\n" + table(head, rows))
    return "\n\n".join(parts)


# ---------------------------------------------------------------- main

def loadavg():
    try:
        with open("/proc/loadavg", encoding="ascii") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "?"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--server", default=DEFAULT_SERVER, help="sculpt-server binary")
    ap.add_argument("--only", help="run the cases whose name contains this substring")
    ap.add_argument("--keep", metavar="DIR", help="keep stroke files and OBJ outputs in DIR")
    ap.add_argument("--json", metavar="FILE", help="also write every result as JSON ('-': stdout)")
    ap.add_argument("--timeout", type=float, default=300, help="seconds per run (default 300)")
    ap.add_argument("--blender", action="store_true",
                    help="also run Blender's Dyntopo on the Draw and drag cases (bench/blender_dyntopo.py)")
    ap.add_argument("--blender-bin", default="blender")
    ap.add_argument("--blender-threads", type=int, default=1,
                    help="Blender's -t (default 1: our engine sculpts a dab on one thread)")
    ap.add_argument("--blender-dabs-per-call", type=int, default=0,
                    help="passed to blender_dyntopo.py --dabs-per-call (default 0: one "
                         "brush_stroke call per stroke)")
    ap.add_argument("--blender-timeout", type=float, default=900, help="seconds per Blender run")
    ap.add_argument("--blender-max-gb", type=float, default=8,
                    help="address-space limit of a Blender run, GiB (default 8; 0: none)")
    ap.add_argument("--blender-matched", action="store_true",
                    help="also run Blender's Draw at strength sqrt(0.1 s), which moves a "
                         "dab's centre as far as our strength s does")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    args = ap.parse_args()

    cases = make_cases()
    if args.only:
        cases = [c for c in cases if args.only in c["name"]]
    if args.list:
        for c in cases:
            print(c["name"], c["base"], f"~{c['estimated_faces']:,} faces" if "estimated_faces" in c else "")
        return 0
    if not cases:
        print(f"no case matches --only {args.only!r}", file=sys.stderr)
        return 2
    if not os.access(args.server, os.X_OK):
        print(f"{args.server}: not an executable (build it, or give --server)", file=sys.stderr)
        return 2

    if args.keep:
        os.makedirs(args.keep, exist_ok=True)
        folder, tmp = args.keep, None
    else:
        tmp = tempfile.TemporaryDirectory(prefix="brush_shapes.")
        folder = tmp.name

    t_all = time.monotonic()
    load_before = loadavg()
    results = []
    try:
        for case in cases:
            res = run_ours(args.server, case, folder, args.timeout)
            res["group"] = case["group"]
            if res.get("obj"):
                xyz, tri = read_obj(res["obj"])
                res.update(shape_measures(xyz, case["surface"]))
                if "pull" in case:
                    res["pull"] = pull_measures(xyz, case["pull"])
                if args.blender and case["group"] == "draw":
                    # the same definition over our OBJ: a check of the Python measure
                    # against the engine's whole_mesh.bends_over_30
                    res["bends_from_obj"] = bend_measures(xyz, tri)
                del xyz, tri
                if not args.keep:
                    os.remove(res["obj"])
            if args.blender and case["group"] == "drag" and case["blender_base"] and "report" in res:
                res["blender"] = run_blender(args, case, res, folder, args.blender_timeout)
            if args.blender and case["group"] == "draw" and "report" in res:
                b = res["blender"] = run_blender(args, case, res, folder, args.blender_timeout)
                sb = blender_matched_strength(case["strength"])
                if args.blender_matched and abs(sb - case["strength"]) > 1e-9:
                    res["blender_matched"] = run_blender(args, case, res, folder,
                                                         args.blender_timeout, strength=sb)
            rep = res.get("report", {})
            msg = (f"{case['name']}: {rep.get('faces_after', '-')} faces, "
                   f"{res.get('seconds', 0):.1f} s")
            for key in ("blender", "blender_matched"):
                if key in res:
                    b = res[key]
                    if "faces_after" in b:
                        msg += f"; {key} {b['faces_after']} faces, {b.get('seconds', 0):.1f} s"
                    else:
                        msg += f"; {key}: {b.get('error') or b.get('skipped')}"
            print(msg, file=sys.stderr, flush=True)
            results.append(res)
    finally:
        if tmp is not None:
            tmp.cleanup()
    seconds = time.monotonic() - t_all

    print(render(results, args.blender))
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"\n{len(results)} cases in {seconds:.0f} s ({stamp}; load average {load_before} "
          f"before, {loadavg()} after; {os.cpu_count()} cores)")
    if args.json:
        for r in results:
            r.pop("obj", None)
            if not args.keep:
                r.pop("strokes", None)
        text = json.dumps({"seconds": seconds, "results": results}, indent=1)
        if args.json == "-":
            print(text)
        else:
            with open(args.json, "w", encoding="utf-8") as f:
                f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
