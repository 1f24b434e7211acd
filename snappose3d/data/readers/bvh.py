"""A small generic BVH reader and vectorised forward kinematics.

Convention (the usual one of BVH writers such as MotionBuilder and of readers such as
Blender's importer), for a joint j with parent p:

* local transform = translation, then rotation: ``x_parent = t_j + R_j @ x_local``;
* ``R_j`` is the product of the rotation channels *in the order listed*, each an active
  right-handed rotation about the joint's own axis, so ``CHANNELS ... Zrotation Xrotation
  Yrotation`` gives ``R_j = Rz(z) @ Rx(x) @ Ry(y)`` (intrinsic Z, then X', then Y'');
* ``t_j`` is the OFFSET, except that a position channel (``Xposition`` ...) *replaces* the
  matching OFFSET component in that frame (the root's position channels are the absolute
  position of the root, not an addition to its OFFSET);
* world: ``pos_j = pos_p + W_p @ t_j`` and ``W_j = W_p @ R_j``.

End Sites become joints named ``<parent>_end`` with no channels. Units are the file's.
"""
from __future__ import annotations

import gzip
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_AXES = {"X": 0, "Y": 1, "Z": 2}
_CHANNELS = {f"{a}{kind}" for a in "XYZ" for kind in ("position", "rotation")}


@dataclass(frozen=True, eq=False)
class Motion:
    names: tuple[str, ...]
    parents: tuple[int, ...]  # -1 for the root; a parent always comes before its children
    offsets: np.ndarray  # (J, 3) file units
    channels: tuple[tuple[str, ...], ...]  # per joint, in file order; () for End Sites
    values: np.ndarray  # (F, C) raw channel values, C = sum of len(channels)
    frame_time: float  # seconds

    @property
    def num_frames(self) -> int:
        return int(self.values.shape[0])

    def channel_index(self, joint: int) -> int:
        """Column in ``values`` of the first channel of ``joint``."""
        return sum(len(c) for c in self.channels[:joint])


def _read_text(path: Path) -> str:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", encoding="utf-8", errors="strict") as f:  # type: ignore[operator]
        return f.read()


def parse_bvh(text: str, source: str = "<string>") -> Motion:
    """Parse BVH text; ``source`` names the file in error messages. Comment lines (``#``)
    between the hierarchy and ``MOTION`` are skipped (snappose3d.motion writes its units there)."""
    lines = text.splitlines()
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end_sites: set[int] = set()
    stack: list[int] = []  # open joints and End Sites, innermost last
    pending: int | None = None  # joint declared, its "{" not yet seen
    i = 0

    def fail(msg: str, line_no: int) -> ValueError:
        shown = lines[line_no].strip() if 0 <= line_no < len(lines) else "<end of file>"
        return ValueError(f"{source}: line {line_no + 1}: {msg} (got {shown!r})")

    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines) or lines[i].strip() != "HIERARCHY":
        raise fail("expected 'HIERARCHY'", i)
    i += 1
    while i < len(lines):
        tok = lines[i].split()
        if not tok:
            i += 1
            continue
        key = tok[0]
        if pending is not None and key != "{":
            raise fail(f"expected '{{' after the declaration of {names[pending]}", i)
        if key in ("ROOT", "JOINT"):
            if (key == "ROOT") != (not stack and not names) or len(tok) != 2:
                raise fail(f"unexpected {key} (one ROOT first, JOINTs inside a joint, each named)", i)
            if stack and stack[-1] in end_sites:
                raise fail("JOINT inside an End Site", i)
            names.append(tok[1])
            parents.append(stack[-1] if stack else -1)
            offsets.append([np.nan] * 3)
            channels.append(())
            pending = len(names) - 1
        elif key == "End" and tok[1:] == ["Site"]:
            if not stack or stack[-1] in end_sites:
                raise fail("End Site outside a joint", i)
            end_sites.add(len(names))
            names.append(f"{names[stack[-1]]}_end")
            parents.append(stack[-1])
            offsets.append([np.nan] * 3)
            channels.append(())
            pending = len(names) - 1
        elif key == "{":
            if pending is None:
                raise fail("'{' without a ROOT, JOINT or End Site before it", i)
            stack.append(pending)
            pending = None
        elif key == "}":
            if not stack:
                raise fail("unbalanced '}'", i)
            j = stack.pop()
            if np.isnan(offsets[j]).any():
                raise fail(f"{names[j]} has no OFFSET", i)
            if not stack:
                i += 1
                break
        elif key == "OFFSET":
            if not stack or not np.isnan(offsets[stack[-1]]).any():
                raise fail("OFFSET outside a joint or given twice", i)
            try:
                vals = [float(v) for v in tok[1:]]
            except ValueError:
                raise fail("OFFSET values are not numbers", i) from None
            if len(vals) != 3:
                raise fail(f"OFFSET needs 3 numbers, has {len(vals)}", i)
            offsets[stack[-1]] = vals
        elif key == "CHANNELS":
            j = stack[-1] if stack else -1
            if j < 0 or j in end_sites:
                raise fail("CHANNELS outside a joint (End Sites have none)", i)
            try:
                n = int(tok[1])
            except (IndexError, ValueError):
                raise fail("CHANNELS needs a count", i) from None
            chans = tuple(tok[2:])
            if len(chans) != n or not set(chans) <= _CHANNELS or len(set(chans)) != n or channels[j]:
                raise fail(f"CHANNELS needs {n} distinct names from {sorted(_CHANNELS)}, once per joint", i)
            channels[j] = chans
        else:
            raise fail("unknown keyword in HIERARCHY (or a '}' missing before it)", i)
        i += 1
    else:
        raise fail("HIERARCHY not closed (missing '}')", i)
    if not names:
        raise fail("no ROOT", i)

    # MOTION section (blank lines and comment lines, "#", before it are skipped)
    while i < len(lines) and (not lines[i].strip() or lines[i].lstrip().startswith("#")):
        i += 1
    if i >= len(lines) or lines[i].strip() != "MOTION":
        raise fail("expected 'MOTION'", i)
    i += 1
    frames = _header_number(lines, i, "Frames:", fail)
    frame_time = _header_number(lines, i + 1, "Frame Time:", fail)
    if not frames.is_integer() or frames < 0 or not frame_time > 0:
        raise fail("'Frames:' must be a count >= 0 and 'Frame Time:' positive", i)
    i += 2
    n_chan = sum(len(c) for c in channels)
    rows = [k for k in range(i, len(lines)) if lines[k].strip()]
    if len(rows) != int(frames):
        raise fail(f"'Frames: {int(frames)}' but {len(rows)} frame lines follow", i - 2)
    values = np.empty((len(rows), n_chan))
    for f, k in enumerate(rows):
        parts = lines[k].split()
        if len(parts) != n_chan:
            raise fail(f"frame {f} has {len(parts)} values, the hierarchy has {n_chan} channels", k)
        try:
            values[f] = [float(v) for v in parts]
        except ValueError:
            raise fail(f"frame {f} holds a value that is not a number", k) from None
    if not np.isfinite(values).all():
        bad = rows[int(np.nonzero(~np.isfinite(values).all(axis=1))[0][0])]
        raise fail("non-finite value in a frame", bad)
    return Motion(tuple(names), tuple(parents), np.asarray(offsets, dtype=float), tuple(channels),
                  values, float(frame_time))


def _header_number(lines: list[str], i: int, label: str, fail) -> float:
    line = lines[i].strip() if i < len(lines) else ""
    if not line.startswith(label):
        raise fail(f"expected '{label} <number>'", i)
    try:
        return float(line[len(label):])
    except ValueError:
        raise fail(f"'{label}' is not followed by a number", i) from None


def read_bvh(path: str | Path) -> Motion:
    """Read a ``.bvh`` or gzipped ``.bvh.gz`` file."""
    path = Path(path)
    try:
        text = _read_text(path)
    except (OSError, UnicodeDecodeError, EOFError) as exc:
        raise ValueError(f"{path}: cannot read as (gzipped) text BVH: {exc}") from exc
    return parse_bvh(text, str(path))


def axis_rotation(axis: int, degrees: np.ndarray) -> np.ndarray:
    """(..., 3, 3) active right-handed rotation about axis 0=x, 1=y, 2=z."""
    a = np.deg2rad(degrees)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    u, v = (axis + 1) % 3, (axis + 2) % 3
    r[..., axis, axis] = 1.0
    r[..., u, u] = c
    r[..., v, v] = c
    r[..., v, u] = s
    r[..., u, v] = -s
    return r


def local_transforms(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame local translation (F, J, 3) and rotation (F, J, 3, 3) of every joint."""
    f, j = motion.num_frames, len(motion.names)
    trans = np.broadcast_to(motion.offsets, (f, j, 3)).copy()
    rots = np.broadcast_to(np.eye(3), (f, j, 3, 3)).copy()
    col = 0
    for k, chans in enumerate(motion.channels):
        for name in chans:
            axis = _AXES[name[0]]
            v = motion.values[:, col]
            if name.endswith("position"):
                trans[:, k, axis] = v
            else:
                rots[:, k] = rots[:, k] @ axis_rotation(axis, v)
            col += 1
    return trans, rots


def forward_kinematics(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World positions (F, J, 3), file units, and world rotations (F, J, 3, 3) of each joint's frame."""
    trans, rots = local_transforms(motion)
    pos = np.empty_like(trans)
    world = np.empty_like(rots)
    for k, p in enumerate(motion.parents):
        if p < 0:
            pos[:, k], world[:, k] = trans[:, k], rots[:, k]
        else:
            pos[:, k] = pos[:, p] + np.einsum("fab,fb->fa", world[:, p], trans[:, k])
            world[:, k] = world[:, p] @ rots[:, k]
    return pos, world
