"""An interactive HTML page of a ``snappose3d predict`` document: one file, no network.

Left, each frame with its 2D skeletons; right, the lifted people in 3D (drag rotates, the
wheel zooms; in the document's world frame, on the floor found and with the camera marked,
where it has one), with each joint's hypotheses as a point cloud coloured by its spread; a
slider and play button for a video; a switch between the lifted and the smoothed poses where
the document has both. People found but not lifted are drawn dimmed, their note under the
views. The page script (``viewer.js`` beside this module) and the frames (JPEG data URIs,
:func:`frame_jpeg`, encoded by the caller while it has each frame: predict decodes a video
once) are written into the page, so that it opens from a disk, a mail or an archive, offline.
"""
from __future__ import annotations

import base64
import html
import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ...figures import NOT_LIFTED_MARK, SIDE_COLOURS, shrink
from ...files import AtomicFile
from ...skeleton import BONES, JOINT_NAMES, LEFT, RIGHT
from .. import FALLBACK_FPS

MAX_SIDE = 640  # px, the longer side of an embedded frame: ~30-60 kB a frame at JPEG quality 80
JPEG_QUALITY = 80
SCRIPT_PATH = Path(__file__).with_name("viewer.js")
COLOURS = SIDE_COLOURS  # the pictures' colours, so that the page and the PNG agree

# Only in a page whose document has smoothed poses: shows them (checked) or the lifted ones.
SMOOTHED_SWITCH = '\n<label><input id="show-smoothed" type="checkbox" checked> smoothed</label>'
_PAGE_HEAD = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title} - snappose3d</title>
<link rel="icon" href="data:,">
<style>
body {{ margin: 0; font: 14px system-ui, sans-serif; background: #fff; color: #222; }}
header {{ display: flex; flex-wrap: wrap; align-items: center; gap: 6px 16px; padding: 8px 12px; border-bottom: 1px solid #ddd; }}
header input[type=range] {{ width: 280px; vertical-align: middle; }}
main {{ display: flex; gap: 12px; padding: 12px; align-items: flex-start; }}
canvas {{ display: block; }}
#view3d {{ cursor: grab; touch-action: none; border: 1px solid #ddd; }}
#view3d:active {{ cursor: grabbing; }}
.hint, footer {{ color: #666; font-size: 12px; }}
footer {{ padding: 0 12px 12px; }}
[hidden] {{ display: none !important; }}
</style></head>
<body data-image="loading">
<header><b>{title}</b>
<span>frame <span id="frame-index">0</span> <span id="frame-info"></span></span>
<span id="player" hidden><button id="play" type="button">play</button>
<input id="slider" type="range" min="0" max="0" value="0" step="1" aria-label="frame"></span>
<label><input id="show-hypotheses" type="checkbox" checked> hypotheses</label>{smoothed_switch}
<canvas id="legend" width="240" height="40" title="per-joint spread of the hypotheses"></canvas>
<span class="hint">3D: drag to rotate, wheel to zoom, double-click to reset</span></header>
<main><canvas id="view2d"></canvas><canvas id="view3d"></canvas></main>
<footer id="notes"></footer>
"""


def _mm(metres) -> list | None:
    """Metres -> nested lists of integer mm (null where not finite): a third the size of the
    JSON's 4-decimal floats, and finer than the lifter's error by far."""
    if metres is None:
        return None
    a = np.round(np.asarray(metres, dtype=float) * 1000.0)
    finite = np.isfinite(a)
    out = np.where(finite, a, 0).astype(np.int64).astype(object)
    out[~finite] = None
    return out.tolist()


def _page_world(world: dict | None) -> dict | None:
    """What the page script reads of the document's world frame (None: none): the rotation
    and the camera's position (m) that take camera-frame points (m) to it, and the camera's
    pitch and height for the caption."""
    if not world:
        return None
    camera = world["camera"]
    return {"rotation": camera["rotation"], "position": camera["position"],
            "pitch_deg": camera["pitch_deg"], "height": camera["height"]}


def _page_fields(doc: dict, smoothed: bool) -> dict:
    """What the page script reads, less the frames: the skeleton from the constants."""
    return {"source": Path(doc.get("source", "")).name, "kind": doc.get("kind", "image"),
            "fps": doc.get("fps") or FALLBACK_FPS, "smoothed": smoothed, "not_lifted_mark": NOT_LIFTED_MARK,
            "world": _page_world(doc.get("world")),
            "skeleton": {"joint_names": list(JOINT_NAMES), "bones": [list(b) for b in BONES], "left": list(LEFT),
                         "right": list(RIGHT), "colours": COLOURS}}


def _page_frame(f: dict) -> dict:
    """What the page script reads of one frame: only what it draws."""
    return {"index": f["index"], "name": f.get("name", str(f["index"])), "time_s": f.get("time_s"),
            "size": f["image_size"],
            "people": [{"track": p.get("track"), "box": p.get("box"), "keypoints_2d": p["keypoints_2d"],
                        "visible": p["visible"], "pose_3d": _mm(p.get("pose_3d")), "root": _mm(p.get("root_camera")),
                        "hypotheses": _mm(p.get("hypotheses")), "joint_std": _mm(p.get("joint_std")),
                        "note": p.get("note"),
                        **({"pose_3d_smoothed": _mm(p["pose_3d_smoothed"]),
                            "root_smoothed": _mm(p.get("root_camera_smoothed"))} if "pose_3d_smoothed" in p else {})}
                       for p in f["people"]]}


def frame_jpeg(image: np.ndarray) -> bytes:
    """An RGB uint8 frame as the page embeds it: a JPEG of JPEG_QUALITY, its longer side cut
    to MAX_SIDE (the page scales the 2D from image_size to whatever size the frame is drawn at)."""
    import cv2

    small = shrink(np.ascontiguousarray(image, dtype=np.uint8), MAX_SIDE)
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(small, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise ValueError(f"could not encode a {image.shape[1]}x{image.shape[0]} frame as JPEG")
    return buf.tobytes()


def _script_json(data: dict) -> str:
    # "<" only occurs inside JSON strings, where \u003c means the same: no "</script>" can end the block early.
    return json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")


def write_viewer(doc: dict, frames: Iterable[bytes | None], path: str | Path) -> Path:
    """Write the viewer of ``doc`` (a ``snappose3d predict`` document, as its JSON loads) to
    ``path`` and return it. ``frames`` yields the JPEG of each of ``doc``'s frames in order
    (:func:`frame_jpeg`), or None for a frame drawn without its image (so does a frame past the
    end of ``frames``); it is read lazily, one frame at a time. ``doc["frames"]`` is read twice
    in order, one frame at a time, and nothing of a frame is kept once written (a video's are
    read back from its JSON: :class:`.sinks.Frames`). The file lands whole (AtomicFile)."""
    path = Path(path)
    if doc.get("joint_names", list(JOINT_NAMES)) != list(JOINT_NAMES):
        raise ValueError(f"the document's joint_names are not snappose3d's: {doc.get('joint_names')}")
    script = SCRIPT_PATH.read_text(encoding="utf-8")
    assert "</script" not in script.lower()  # it is inlined as is
    jpegs = iter(frames)
    fields = _page_fields(doc, smoothed=any("pose_3d_smoothed" in p for f in doc["frames"] for p in f["people"]))
    switch = SMOOTHED_SWITCH if fields["smoothed"] else ""
    with AtomicFile(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(_PAGE_HEAD.format(title=html.escape(fields["source"] or "snappose3d"), smoothed_switch=switch))
        # The page's data, its frames last, a frame at a time: the text json.dumps gives the whole.
        fh.write(f'<script id="snappose3d-doc" type="application/json">{_script_json(fields)[:-1]},"frames":[')
        n = 0
        for n, f in enumerate(doc["frames"], 1):
            fh.write(("," if n > 1 else "") + _script_json(_page_frame(f)))
        fh.write("]}</script>\n")
        for i in range(n):
            jpeg = next(jpegs, None)
            if jpeg is not None:  # the page looks these up by id; a frame without one is drawn on a blank canvas
                uri = "data:image/jpeg;base64," + base64.b64encode(jpeg).decode("ascii")
                fh.write(f'<script id="frame-{i}" type="text/plain">{uri}</script>\n')
        fh.write(f"<script>\n{script}</script>\n</body></html>\n")
    return path
