"""Open snappose3d's motion files in the tools they are made for, headless (issue #25, item 5).

    python scripts/check_exports.py blender A.bvh [B.bvh ...] [--render PNG]
    python scripts/check_exports.py opensim A.trc [B.trc ...]
    python scripts/check_exports.py docs [--video MP4] [--blender-python PY] [--out DIR]

* ``blender``: imports each BVH with Blender's own importer (``bpy.ops.import_anim.bvh`` with
  its defaults: scale 1, forward -Z, up Y) and measures over every frame the joints' heights
  along Blender's +Z (the head above the ankles; the lowest ankle's height, the floor's z = 0
  in a world-frame file), the frame count and the scene's frame rate; ``--render`` renders
  the middle frame (Workbench, 640 x 400) with each skeleton as spheres and sticks on a floor
  plane at z = 0. It needs ``bpy`` (``pip install bpy``: Python 3.11 only, numpy < 2, about
  820 MB installed), so it imports nothing of snappose3d and runs in a Python of its own.
* ``opensim``: loads each TRC with OpenSim's ``TimeSeriesTableVec3`` and reports its marker
  names, frames, rate, units and heights along its y (up). It needs ``opensim`` (``pip install
  opensim``, about 280 MB installed).
* ``docs``: ``snappose3d predict`` on a video (default: the shared Pose2Sim sample cam03)
  with ``--smooth --export bvh,trc`` into ``--out``, then both checks (Blender through
  ``--blender-python``, default this Python) and the rendered frame, written to
  ``docs/exports/`` (``blender_frame.png``, ``checks.json``).

Each check prints one JSON object: {"files": [one object per file]}.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "exports"
SAMPLE_VIDEO = ROOT.parent / "shared" / "samples" / "pose2sim_multiperson" / "videos" / "cam03.mp4"
# The joints measured, named as snappose3d.skeleton.JOINT_NAMES (tests/test_exports.py checks it).
HEAD, ANKLES, PELVIS = "head", ("r_ankle", "l_ankle"), "pelvis"
RENDER_SIZE = (640, 400)
COLOURS = [(0.85, 0.2, 0.15, 1.0), (0.15, 0.4, 0.85, 1.0), (0.2, 0.65, 0.3, 1.0), (0.8, 0.55, 0.1, 1.0)]


# ------------------------------------------------------------------------------ Blender
def blender(paths: list[Path], render: Path | None = None) -> dict:
    """Import each BVH into one empty Blender scene and measure it (the module docstring);
    with ``render``, render the middle frame of the first to that PNG."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    files, armatures = [], []
    for path in paths:
        bpy.ops.import_anim.bvh(filepath=str(path), global_scale=1.0, axis_forward="-Z", axis_up="Y",
                                update_scene_fps=True, update_scene_duration=True)
        armature = bpy.context.active_object
        armatures.append(armature)
        action = armature.animation_data.action
        first, last = (int(round(v)) for v in action.frame_range)
        heights = {"head": [], "ankle": [], "pelvis": [], "upright": 0}
        for f in range(first, last + 1):
            scene.frame_set(f)
            z = {b.name: (armature.matrix_world @ b.head).z for b in armature.pose.bones}
            ankle = min(z[a] for a in ANKLES)
            heights["head"].append(z[HEAD])
            heights["ankle"].append(ankle)
            heights["pelvis"].append(z[PELVIS])
            heights["upright"] += z[HEAD] > z[PELVIS] > max(z[a] for a in ANKLES)
        files.append({"file": Path(path).name, "bones": len(armature.pose.bones), "frames": last - first + 1,
                      "scene_fps": scene.render.fps / scene.render.fps_base,
                      "frames_upright": heights["upright"],
                      "lowest_ankle_z": _summary(heights["ankle"]), "head_z": _summary(heights["head"]),
                      "pelvis_z": _summary(heights["pelvis"])})
    if render is not None:
        _render(bpy, armatures, render)
    return {"blender": bpy.app.version_string, "files": files}


def _summary(values: list[float]) -> dict:
    return {"min": round(min(values), 4), "median": round(statistics.median(values), 4), "max": round(max(values), 4)}


def _render(bpy, armatures: list, path: Path) -> None:
    """The first armature's middle frame, each skeleton as spheres and sticks on a floor plane
    at z = 0, seen from the front left and above, rendered by Workbench to ``path``."""
    from mathutils import Vector

    scene = bpy.context.scene
    first, last = (int(round(v)) for v in armatures[0].animation_data.action.frame_range)
    scene.frame_set((first + last) // 2)
    points = []
    for k, armature in enumerate(armatures):
        material = bpy.data.materials.new(f"person{k}")
        material.diffuse_color = COLOURS[k % len(COLOURS)]
        joints = {b.name: armature.matrix_world @ b.head for b in armature.pose.bones}
        points += joints.values()
        for b in armature.pose.bones:
            bpy.ops.mesh.primitive_uv_sphere_add(radius=0.03, location=joints[b.name], segments=12, ring_count=6)
            bpy.context.active_object.data.materials.append(material)
            if b.parent is not None:
                a, c = joints[b.parent.name], joints[b.name]
                length = (c - a).length
                if length > 1e-6:
                    bpy.ops.mesh.primitive_cylinder_add(radius=0.015, depth=length, location=(a + c) / 2, vertices=8)
                    stick = bpy.context.active_object
                    stick.rotation_mode = "QUATERNION"
                    stick.rotation_quaternion = Vector((0, 0, 1)).rotation_difference(c - a)
                    stick.data.materials.append(material)
    centre = sum(points, Vector()) / len(points)
    bpy.ops.mesh.primitive_plane_add(size=1.0, location=(centre.x, centre.y, 0.0))
    floor = bpy.context.active_object
    floor.scale = (5.0, 5.0, 1.0)
    grey = bpy.data.materials.new("floor")
    grey.diffuse_color = (0.93, 0.93, 0.9, 1.0)
    floor.data.materials.append(grey)
    bpy.ops.object.camera_add(location=centre + Vector((2.0, -3.8, 1.2)))
    camera = bpy.context.active_object
    camera.rotation_mode = "QUATERNION"
    camera.rotation_quaternion = (centre - camera.location).to_track_quat("-Z", "Y")
    camera.data.lens = 30
    scene.camera = camera
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "MATERIAL"
    scene.display.shading.show_shadows = True
    scene.view_settings.view_transform = "Standard"  # the materials' colours as they are
    scene.render.resolution_x, scene.render.resolution_y = RENDER_SIZE
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(path)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.render.render(write_still=True)


# ------------------------------------------------------------------------------ OpenSim
def opensim(paths: list[Path]) -> dict:
    """Load each TRC as OpenSim's marker table (TimeSeriesTableVec3) and measure it."""
    import opensim as osim

    files = []
    for path in paths:
        table = osim.TimeSeriesTableVec3(str(path))
        labels = list(table.getColumnLabels())
        times = list(table.getIndependentColumn())
        rows = table.getNumRows()
        # Frames where the person was not lifted hold NaN markers (empty fields): left out.
        seen = [(h, min(a)) for h, *a in zip(_column_y(table, HEAD), *(_column_y(table, a) for a in ANKLES))
                if math.isfinite(h) and all(math.isfinite(v) for v in a)]
        files.append({"file": Path(path).name, "markers": len(labels), "labels": labels, "frames": rows,
                      "rate": float(table.getTableMetaDataAsString("DataRate")),
                      "units": table.getTableMetaDataAsString("Units"),
                      "time": [round(times[0], 6), round(times[-1], 6)] if times else [],
                      "frames_with_markers": len(seen), "frames_upright": sum(h > a for h, a in seen),
                      "lowest_ankle_y": _summary([a for _, a in seen]), "head_y": _summary([h for h, _ in seen])})
    return {"opensim": osim.GetVersionAndDate(), "files": files}


def _column_y(table, name: str) -> list[float]:
    """A marker's y (OpenSim's up) over the rows of a TimeSeriesTableVec3."""
    col = table.getDependentColumn(name)
    return [col[i].get(1) for i in range(table.getNumRows())]


# ------------------------------------------------------------------------------ docs
def docs(video: Path, out: Path, blender_python: str) -> dict:
    """Predict ``video`` with BVH and TRC exports into ``out``, check both, render the frame."""
    run = [sys.executable, "-m", "snappose3d.cli", "predict", str(video), "--out", str(out), "--smooth",
           "--export", "bvh,trc", "--no-pictures", "--no-viewer",
           "--no-test-flip"]  # its documented figures are without the test flip
    subprocess.run(run, check=True, cwd=ROOT)
    bvh, trc = sorted(out.glob(f"{video.stem}_track*.bvh")), sorted(out.glob(f"{video.stem}_track*.trc"))
    doc = json.loads((out / f"{video.stem}.json").read_text())
    DOCS.mkdir(parents=True, exist_ok=True)
    frame = DOCS / "blender_frame.png"
    done = subprocess.run([blender_python, __file__, "blender", *map(str, bvh), "--render", str(frame)], check=True,
                          capture_output=True, text=True)
    shown = [os.path.relpath(v, ROOT) if v in (str(video), str(out)) else v for v in run[2:]]
    result = {"video": video.name, "command": " ".join(shown), "world": doc["world"], "exported": doc["exported"],
              "warnings": doc["warnings"], "blender": json.loads(done.stdout.strip().splitlines()[-1]),
              "opensim": opensim(trc)}
    (DOCS / "checks.json").write_text(json.dumps(result, indent=1) + "\n")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("blender", help="import BVH files into Blender (needs bpy)")
    b.add_argument("files", nargs="+", type=Path)
    b.add_argument("--render", type=Path, default=None, help="render the first file's middle frame to this PNG")
    o = sub.add_parser("opensim", help="load TRC files in OpenSim (needs opensim)")
    o.add_argument("files", nargs="+", type=Path)
    d = sub.add_parser("docs", help="predict a video, check its exports, render docs/exports/blender_frame.png")
    d.add_argument("--video", type=Path, default=SAMPLE_VIDEO)
    d.add_argument("--out", type=Path, default=ROOT / "runs" / "check_exports")
    d.add_argument("--blender-python", default=sys.executable, help="a Python with bpy (default: this one)")
    args = parser.parse_args()
    if args.command == "blender":
        result = blender(args.files, args.render)
    elif args.command == "opensim":
        result = opensim(args.files)
    else:
        result = docs(args.video, args.out, args.blender_python)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
