"""Apply a stroke file (docs/stroke-files.md) with Blender's Dyntopo and export the result.

    xvfb-run -a -s "-screen 0 1920x1080x24" \
        blender --factory-startup -t 1 --python bench/blender_dyntopo.py -- \
        --base icosphere3|icosphere6|plane --strokes FILE --out OUT.obj [--json REPORT.json]
        [--strength S] [--dabs-per-call N]

The reference that bench/brush_shapes.py --blender compares our engine against (Debian 12's
Blender 3.4.1). It runs inside Blender's Python (bpy); nothing to install besides Blender.

Needs a window. In background mode (`blender -b`) the 3D view's main region has no
RegionView3D (`region.data` is None; the sculpt stroke dereferences it and Blender 3.4.1
segfaults in sculpt.brush_stroke), so the script refuses to run there; under Xvfb
(`apt-get install -y xvfb`, then `xvfb-run blender ...` without `-b`) the window and its
3D view exist and the operator runs headless. The script quits Blender itself
(os._exit, so no quit.blend is written).

What it does:
- Base: `icosphere3` = primitive_ico_sphere_add(subdivisions=4, radius=1), 1,280 faces like
  our `icosphere:3` (Blender counts the icosahedron as subdivision 1; the vertices are not
  placed exactly like ours, but both have one at (0, 0, 1)); `icosphere6` = subdivisions=7,
  81,920 faces like `icosphere:6`; `plane` = primitive_grid_add(32 x 32, size 2) triangulated:
  the 2 x 2 square in z = 0 with 2,048 faces like our `plane`.
- Sculpt mode, Dynamic Topology on, Subdivide Collapse, constant detail.
  Mapping of the detail: our DETAIL_MODE_CONSTANT detailSize d is a target edge length
  (a face splits when its incircle exceeds that of the equilateral triangle of edge d).
  Blender's constant detail is a resolution in "detail per unit": Blender 3.4 sets the
  longest edge to 1 / (constant_detail_resolution * object scale), splits edges longer than
  that and collapses edges shorter than 0.4 of it. So constant_detail_resolution = 1 / d
  (d = 0.01 -> 100). On the standard stroke (tests/data/standard.jsonl) that gives ~50,000
  faces against our 35,156 (Blender's dyntopo is not deterministic: 50,080 / 50,112 /
  50,340 in three runs); the README's earlier measurement with "constant detail 100" gave
  ~51,700. DETAIL_MODE_BRUSH_RELATIVE maps to Blender's Brush detail (detail_percent =
  100 * detailSize); DETAIL_MODE_RELATIVE (screen pixels) is not supported.
- Brush per `begin`: the tool of the same name (Draw, Clay, Crease, Smooth, Inflate, Flatten,
  Pinch, Grab, Snake Hook), strength as given (or --strength), falloff curve preset Smooth
  (3p^2 - 2p^3 of p = 1 - distance/radius: the same curve as our brush_falloff), radius in
  scene units (unified_paint_settings.use_locked_size = 'SCENE', unprojected_radius),
  no front-faces-only, no auto-smooth, pressure as given, invert as pen_flip, mirrorX/Y/Z as
  the mesh's symmetry. Blender's own definitions of strength stay: Draw displaces by
  radius * strength^2 * falloff per dab (ours by 0.1 * radius * strength * falloff), so at
  the same nominal strength Blender's Draw bump is about 3x taller (see docs/benchmarks.md).
- Dabs: each stroke is one bpy.ops.sculpt.brush_stroke(stroke=[...]) call (exec, not modal):
  one stroke element per dab with location = the dab's position, pressure, pen_flip, and
  mouse = the position projected into the 3D view. Draw-like tools use the location only;
  Grab and Snake Hook follow the mouse (Blender unprojects it at the depth of the first dab),
  so for them the view is set orthographic, looking perpendicular to the drag, first.
  Ray dabs are not supported.
- Timing: wall time of each brush_stroke call (including Blender's stroke start and end),
  divided by its dabs. In Blender 3.4.1 that grows with the length of the call (the
  standard stroke: ~30 ms per dab as one call, ~7.4 in calls of 16 dabs); --dabs-per-call N
  splits each stroke into calls of N dabs (each call is then a stroke of Blender's own).
- Output: the mesh as OBJ (positions to 9 significant digits, triangles), and a JSON report
  on stdout on a line starting with BLENDER_DYNTOPO_JSON (and in --json).
"""

import argparse
import json
import math
import os
import sys
import time
import traceback

import bpy
import bmesh
from mathutils import Vector
from bpy_extras.view3d_utils import location_3d_to_region_2d

TOOLS = {
    "BRUSH_TOOL_DRAW": "builtin_brush.Draw",
    "BRUSH_TOOL_CLAY": "builtin_brush.Clay",
    "BRUSH_TOOL_CREASE": "builtin_brush.Crease",
    "BRUSH_TOOL_SMOOTH": "builtin_brush.Smooth",
    "BRUSH_TOOL_INFLATE": "builtin_brush.Inflate",
    "BRUSH_TOOL_FLATTEN": "builtin_brush.Flatten",
    "BRUSH_TOOL_PINCH": "builtin_brush.Pinch",
    "BRUSH_TOOL_GRAB": "builtin_brush.Grab",
    "BRUSH_TOOL_SNAKE_HOOK": "builtin_brush.Snake Hook",
}
DRAG_TOOLS = ("BRUSH_TOOL_GRAB", "BRUSH_TOOL_SNAKE_HOOK")


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    ap = argparse.ArgumentParser(prog="blender_dyntopo.py")
    ap.add_argument("--base", required=True, choices=["icosphere3", "icosphere6", "plane"])
    ap.add_argument("--strokes", required=True, help="stroke file (JSON Lines)")
    ap.add_argument("--out", required=True, help="result mesh, .obj")
    ap.add_argument("--json", help="also write the report to this file")
    ap.add_argument("--strength", type=float,
                    help="use this brush strength instead of the file's")
    ap.add_argument("--dabs-per-call", type=int, default=0,
                    help="split each stroke into brush_stroke calls of this many dabs "
                         "(default 0: one call per stroke)")
    return ap.parse_args(argv)


def read_strokes(path):
    """The stroke file as a list of strokes: (brush dict, [dab dicts])."""
    strokes, current = [], None
    with open(path, encoding="utf-8") as f:
        for lineno, line in enumerate(f, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            ev = json.loads(s)
            where = f"{path}:{lineno}"
            if "begin" in ev:
                if current is not None:
                    raise ValueError(f"{where}: begin inside a stroke")
                current = (ev["begin"].get("brush", {}), [])
            elif "dab" in ev:
                if current is None:
                    raise ValueError(f"{where}: dab outside a stroke")
                if "point" not in ev["dab"]:
                    raise ValueError(f"{where}: only surface-point dabs are supported")
                current[1].append(ev["dab"])
            elif "end" in ev:
                if current is None:
                    raise ValueError(f"{where}: end outside a stroke")
                strokes.append(current)
                current = None
            else:
                raise ValueError(f"{where}: unsupported event {sorted(ev)} (undo/redo)")
    if current is not None:
        strokes.append(current)
    return strokes


def vec(d):
    return Vector((float(d.get("x", 0.0)), float(d.get("y", 0.0)), float(d.get("z", 0.0))))


def build_base(kind):
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob, do_unlink=True)
    if kind in ("icosphere3", "icosphere6"):
        level = int(kind[-1])
        bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=level + 1, radius=1.0,
                                              location=(0, 0, 0))
        expect = 20 * 4 ** level
    else:
        bpy.ops.mesh.primitive_grid_add(x_subdivisions=32, y_subdivisions=32, size=2.0,
                                        location=(0, 0, 0))
        bm = bmesh.new()
        bm.from_mesh(bpy.context.object.data)
        bmesh.ops.triangulate(bm, faces=bm.faces[:])
        bm.to_mesh(bpy.context.object.data)
        bm.free()
        expect = 2048
    ob = bpy.context.object
    n = len(ob.data.polygons)
    if n != expect:
        raise RuntimeError(f"base {kind}: {n} faces, expected {expect}")
    return ob


def view3d_context():
    win = bpy.context.window_manager.windows[0]
    screen = win.screen
    for area in screen.areas:
        if area.type != "VIEW_3D":
            continue
        for region in area.regions:
            if region.type == "WINDOW":
                return {"window": win, "screen": screen, "area": area, "region": region}
    raise RuntimeError("no 3D view in the startup screen")


def set_view_for_drag(ctx, dabs):
    """Orthographic view looking perpendicular to the drag (Grab, Snake Hook)."""
    first, last = vec(dabs[0]["point"]["position"]), vec(dabs[-1]["point"]["position"])
    normal = vec(dabs[0]["point"].get("normal", {"z": 1}))
    drag = last - first
    look = drag.cross(normal) if drag.length > 0 else Vector((0, 1, 0))
    if look.length < 1e-9 * max(drag.length, 1e-30):
        look = drag.orthogonal()
    look.normalize()
    rv3d = ctx["area"].spaces.active.region_3d
    rv3d.view_perspective = "ORTHO"
    rv3d.view_rotation = Vector((0, 0, -1)).rotation_difference(look)
    rv3d.view_location = (first + last) * 0.5
    rv3d.view_distance = max(3.0, 3.0 * drag.length)
    redraw(ctx)


def redraw(ctx):
    with bpy.context.temp_override(**ctx):
        bpy.ops.wm.redraw_timer(type="DRAW_WIN_SWAP", iterations=1)


def configure_brush(ctx, ob, brush_msg, strength_override):
    tool = brush_msg.get("tool", "")
    if tool not in TOOLS:
        raise ValueError(f"unsupported tool {tool!r}")
    with bpy.context.temp_override(**ctx):
        res = bpy.ops.wm.tool_set_by_id(name=TOOLS[tool])
        if "FINISHED" not in res:
            raise RuntimeError(f"tool_set_by_id({TOOLS[tool]}) -> {res}")
    scene = bpy.context.scene
    ts = scene.tool_settings
    sd = ts.sculpt
    brush = sd.brush
    radius = float(brush_msg["radius"])
    strength = float(brush_msg.get("strength", 0.5))
    if strength_override is not None:
        strength = strength_override
    brush.strength = strength
    brush.curve_preset = "SMOOTH"
    brush.use_frontface = False
    brush.auto_smooth_factor = 0.0
    brush.use_pressure_strength = True   # the dab's pressure multiplies the strength, as ours
    brush.use_pressure_size = False
    brush.use_locked_size = "SCENE"
    brush.unprojected_radius = radius
    ups = ts.unified_paint_settings
    ups.use_locked_size = "SCENE"
    ups.unprojected_radius = radius
    mode = brush_msg.get("detailMode", "DETAIL_MODE_CONSTANT")
    detail = float(brush_msg.get("detailSize", 0.0))
    sd.detail_refine_method = "SUBDIVIDE_COLLAPSE"
    if mode == "DETAIL_MODE_CONSTANT":
        sd.detail_type_method = "CONSTANT"
        sd.constant_detail_resolution = 1.0 / detail
    elif mode == "DETAIL_MODE_BRUSH_RELATIVE":
        sd.detail_type_method = "BRUSH"
        sd.detail_percent = 100.0 * detail
    else:
        raise ValueError(f"unsupported detail mode {mode}")
    me = ob.data
    me.use_mirror_x = bool(brush_msg.get("mirrorX", False))
    me.use_mirror_y = bool(brush_msg.get("mirrorY", False))
    me.use_mirror_z = bool(brush_msg.get("mirrorZ", False))
    return {"tool": tool, "blender_brush": brush.name, "radius": radius, "strength": strength,
            "detail_type": sd.detail_type_method,
            "constant_detail_resolution": sd.constant_detail_resolution}


def stroke_elements(ctx, brush_msg, dabs):
    invert = bool(brush_msg.get("invert", False))
    region = ctx["region"]
    rv3d = ctx["area"].spaces.active.region_3d
    out = []
    for i, dab in enumerate(dabs):
        loc = vec(dab["point"]["position"])
        m = location_3d_to_region_2d(region, rv3d, loc)
        mouse = (float(m.x), float(m.y)) if m is not None else (0.0, 0.0)
        out.append({
            "name": "", "location": tuple(loc), "mouse": mouse, "mouse_event": mouse,
            "pressure": float(dab.get("pressure", 1.0)), "size": 50.0, "pen_flip": invert,
            "x_tilt": 0.0, "y_tilt": 0.0, "time": i / 60.0, "is_start": i == 0,
        })
    return out


def write_obj(ob, path):
    me = ob.data
    mw = ob.matrix_world
    with open(path, "w", encoding="utf-8") as f:
        f.write(f"# blender_dyntopo.py: {len(me.vertices)} vertices, {len(me.polygons)} faces\n")
        for v in me.vertices:
            p = mw @ v.co
            f.write(f"v {p.x:.9g} {p.y:.9g} {p.z:.9g}\n")
        for poly in me.polygons:
            f.write("f " + " ".join(str(i + 1) for i in poly.vertices) + "\n")


def main():
    args = parse_args()
    t_start = time.perf_counter()
    if bpy.app.background:
        raise SystemExit("blender_dyntopo.py needs a window: in background mode (-b) the 3D "
                         "view has no RegionView3D and sculpt.brush_stroke crashes Blender "
                         "3.4.1. Run it as: xvfb-run -a blender --factory-startup --python "
                         "bench/blender_dyntopo.py -- ...")
    strokes = read_strokes(args.strokes)
    ob = build_base(args.base)
    faces_before = len(ob.data.polygons)
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    ctx = view3d_context()
    bpy.ops.object.mode_set(mode="SCULPT")
    with bpy.context.temp_override(**ctx):
        if not ob.use_dynamic_topology_sculpting:
            bpy.ops.sculpt.dynamic_topology_toggle()
    if not ob.use_dynamic_topology_sculpting:
        raise RuntimeError("could not enable dynamic topology")

    report = {"base": args.base, "strokes": args.strokes, "faces_before": faces_before,
              "blender": bpy.app.version_string, "threads": bpy.context.scene.render.threads,
              "stroke_reports": []}
    dabs_total, seconds_dabs = 0, 0.0
    for brush_msg, dabs in strokes:
        if not dabs:
            continue
        info = configure_brush(ctx, ob, brush_msg, args.strength)
        if brush_msg.get("tool") in DRAG_TOOLS:
            set_view_for_drag(ctx, dabs)
        elements = stroke_elements(ctx, brush_msg, dabs)
        step = args.dabs_per_call if args.dabs_per_call > 0 else len(elements)
        dt = 0.0
        for k in range(0, len(elements), step):
            part = [dict(e, is_start=(j == 0)) for j, e in enumerate(elements[k:k + step])]
            with bpy.context.temp_override(**ctx):
                if not bpy.ops.sculpt.brush_stroke.poll():
                    raise RuntimeError("sculpt.brush_stroke.poll() failed")
                t0 = time.perf_counter()
                res = bpy.ops.sculpt.brush_stroke(stroke=part, mode="NORMAL")
                dt += time.perf_counter() - t0
            if "FINISHED" not in res:
                raise RuntimeError(f"sculpt.brush_stroke -> {res}")
        dabs_total += len(dabs)
        seconds_dabs += dt
        info.update({"dabs": len(dabs), "ms_per_dab_mean": 1000.0 * dt / len(dabs)})
        report["stroke_reports"].append(info)

    bpy.ops.object.mode_set(mode="OBJECT")  # flushes the dyntopo BMesh into the mesh
    report["faces_after"] = len(ob.data.polygons)
    report["vertices_after"] = len(ob.data.vertices)
    report["dabs"] = dabs_total
    report["ms_per_dab_mean"] = 1000.0 * seconds_dabs / dabs_total if dabs_total else 0.0
    write_obj(ob, args.out)
    report["out"] = args.out
    report["seconds_total"] = time.perf_counter() - t_start
    line = json.dumps(report)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            f.write(line + "\n")
    print("BLENDER_DYNTOPO_JSON " + line, flush=True)


if __name__ == "__main__":
    code = 0
    try:
        main()
    except SystemExit as e:
        print(f"blender_dyntopo.py: {e}", file=sys.stderr, flush=True)
        code = 2
    except Exception:
        traceback.print_exc()
        sys.stderr.flush()
        code = 1
    sys.stdout.flush()
    os._exit(code)
