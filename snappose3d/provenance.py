"""Where a result came from, written into every results file: the command, the models
(file, sha256, config), the data (files and sizes), the package versions, the source
revision and the date. Plain values in: callers pass the configs they loaded."""
from __future__ import annotations

import datetime
import hashlib
import itertools
import os
import platform
import shlex
import subprocess
import sys
from importlib import metadata
from pathlib import Path

PACKAGES = ("snappose3d", "numpy", "torch", "onnxruntime", "diffusers", "timm", "ai-edge-litert", "opencv-python-headless",
            "mediapipe")
HASH_LIMIT = 256 * 2 ** 20  # data files up to this size get a sha256 too; larger ones their size alone
FOLDER_LIMIT = 10_000  # files of a data folder counted and sized
CHUNK = 2 ** 20


def sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(CHUNK), b""):
            digest.update(block)
    return digest.hexdigest()


def command_line(argv: list[str] | None = None) -> str:
    """The command as a user would type it: ``snappose3d ...`` for the CLI, else ``python ...``."""
    argv = list(sys.argv if argv is None else argv)
    head = "snappose3d" if Path(argv[0]).name == "snappose3d" else f"python {argv[0]}"
    return " ".join([head, shlex.join(argv[1:])]).strip()


def describe_data(path: str | Path) -> dict:
    """A data file (size, and sha256 up to HASH_LIMIT) or folder (file count and total size;
    a folder of more than FOLDER_LIMIT files, an image dataset, is counted that far)."""
    path = Path(path)
    if path.is_dir():
        files = list(itertools.islice((p for p in path.rglob("*") if p.is_file()), FOLDER_LIMIT + 1))
        out = {"path": str(path), "files": min(len(files), FOLDER_LIMIT),
               "bytes": sum(p.stat().st_size for p in files[:FOLDER_LIMIT])}
        return {**out, "counted_up_to": FOLDER_LIMIT} if len(files) > FOLDER_LIMIT else out
    if not path.is_file():
        return {"path": str(path), "missing": True}
    size = path.stat().st_size
    return {"path": str(path), "bytes": size, **({"sha256": sha256(path)} if size <= HASH_LIMIT else {})}


def _revision() -> dict | None:
    root = Path(__file__).resolve().parent.parent

    def git(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10)

    try:
        top, commit, status = git("rev-parse", "--show-toplevel"), git("rev-parse", "HEAD"), git("status", "--porcelain")
    except (OSError, subprocess.SubprocessError):
        return None
    if top.returncode != 0 or commit.returncode != 0 or Path(top.stdout.strip()).resolve() != root:
        return None  # an installed package, not a checkout of this project (perhaps inside another one)
    return {"commit": commit.stdout.strip(), "modified_files": len(status.stdout.splitlines())}


def record(*, models: dict[str, tuple[str | Path, dict | None]] | None = None,
           data: list[str | Path] | None = None, argv: list[str] | None = None) -> dict:
    """The provenance of one result: ``models`` {role: (file, its config dict or None)}
    (e.g. {"model": (path, config)}), ``data`` the files or folders read, ``argv`` the
    command (default: this process's)."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return {
        "command": command_line(argv),
        "working_directory": os.getcwd(),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "models": {role: {"path": str(p), "sha256": sha256(p), **({"config": cfg} if cfg is not None else {})}
                   for role, (p, cfg) in (models or {}).items()},
        "data": [describe_data(p) for p in (data or [])],
        "python": platform.python_version(),
        "packages": versions,
        "source": _revision(),
    }
