"""The H36MA hard subset: a frame list over S9 and S11 (``h36ma_framelist.txt``).

Lines look like ``/S9/Directions.54138969/160.jpg``: subject, sequence, camera id and the
1-based image number (frame index = number - 1). Most sequence names are the official
ones of ``metadata.xml``; six are renumbered (S9 ``Discussion``; S11 ``Discussion``,
``Greeting 1``, ``Phoning``, ``Phoning 1``, ``Smoking 1``). A name is matched to its official
sequence; a renumbered one to the subaction of its action that no official name in the list
claims, or, when both are unclaimed (S11 Phoning), by the order of the numbers. Checked:
with this mapping every listed frame lies inside its sequence's length, and the lengths
rule out the other assignment.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


from .h36m import H36MMocap, canonical_action
from ..rows import Rows


@dataclass(frozen=True)
class FrameRef:
    subject: str
    sequence: str  # as written in the list
    action: str  # canonical
    camera: str
    frame: int  # 0-based


def read_framelist(path: str | Path) -> list[FrameRef]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"H36MA frame list not found: {path}")
    refs = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            _, subject, seq_cam, image = line.strip().split("/")
            seq, camera = seq_cam.rsplit(".", 1)
            number = int(image.split(".")[0])
        except ValueError as exc:
            raise ValueError(f"{path}: line {n} is not /<subject>/<sequence>.<camera>/<number>.jpg: {line!r}") from exc
        refs.append(FrameRef(subject, seq, canonical_action(seq), camera, number - 1))
    return refs


def _number(name: str) -> int:
    tail = name.rsplit(" ", 1)
    return int(tail[1]) if len(tail) == 2 and tail[1].isdigit() else 0


def resolve_subactions(refs: list[FrameRef], names: dict[tuple[str, str, int], str]) -> dict[tuple[str, str], int]:
    """{(subject, listed name): subaction} by the rule in the module docstring."""
    official = {(s, n): sub for (s, a, sub), n in names.items()}
    out: dict[tuple[str, str], int] = {}
    groups: dict[tuple[str, str], set[str]] = {}
    for r in refs:
        groups.setdefault((r.subject, r.action), set()).add(r.sequence)
    for (subject, _), listed in groups.items():
        claimed = {official[(subject, n)] for n in listed if (subject, n) in official}
        free = sorted({1, 2} - claimed)
        others = sorted((n for n in listed if (subject, n) not in official), key=_number)
        for n in listed:
            if (subject, n) in official:
                out[(subject, n)] = official[(subject, n)]
        for n, sub in zip(others, free):
            out[(subject, n)] = sub
    return out


def select(mocap: H36MMocap, refs: list[FrameRef]) -> tuple[Rows | None, dict]:
    """Rows (as :meth:`H36MMocap.views`) for the listed frames the data holds (None if it
    holds none), and a coverage report: listed, covered, and the listed sequences that are
    missing."""
    by_key = {(s.subject, s.action, s.subaction): s for s in mocap.sequences}
    subaction = resolve_subactions(refs, mocap.names)
    wanted: dict[tuple, list[int]] = {}
    missing: dict[str, int] = {}
    for r in refs:
        seq = by_key.get((r.subject, r.action, subaction.get((r.subject, r.sequence), 0)))
        if seq is None or r.frame >= len(seq.world):
            label = f"{r.subject} {r.sequence}" + ("" if seq is None else " (frame beyond its end)")
            missing[label] = missing.get(label, 0) + 1
            continue
        wanted.setdefault((r.subject, r.action, seq.subaction, r.camera), []).append(r.frame)
    parts = [mocap.camera_rows(by_key[(subject, action, sub)], camera, frames)
             for (subject, action, sub, camera), frames in sorted(wanted.items())]
    rows = Rows.concatenate(parts) if parts else None
    covered = int(sum(len(v) for v in wanted.values()))
    report = {"listed": len(refs), "covered": covered, "missing_frames": len(refs) - covered,
              "missing_sequences": dict(sorted(missing.items()))}
    return rows, report
