"""Install size: the base install in a fresh virtual environment, and the packages of the
current and previous dependency sets as installed in this environment, measured in one run.

    python benchmarks/bench_install.py [--python python3]

Fresh venv: ``pip install .`` of this checkout (the base install), then the size of the
whole venv on disk (needs the package index) and of its largest installed folders (the
shipped weights are in ``snappose3d``'s). The previous set (everything in one install:
torch's CUDA build, torchvision, timm, diffusers, h5py, mediapipe, onnx and the rest) is
measured as installed here: every distribution it pulls in (the files each one's RECORD
lists), which needs the ``[train,test]`` extras installed.
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LARGEST = 6  # installed folders listed by size
PREVIOUS = ["numpy", "torch", "timm", "torchvision", "diffusers", "safetensors", "click", "tqdm", "matplotlib", "h5py",
            "mediapipe", "onnx", "onnxruntime"]


def _name(requirement: str) -> str:
    return re.split(r"[ ;<>=!~\[(]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def closure(names: list[str]) -> set[str]:
    """The installed distributions ``names`` need, their dependencies included (extras not)."""
    seen, todo = set(), [n.lower() for n in names]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            continue
        seen.add(name)
        todo += [_name(r) for r in dist.requires or [] if "extra ==" not in r]
    return seen


def installed_mb(names: set[str]) -> float:
    total = 0
    for name in names:
        for f in metadata.distribution(name).files or []:
            path = Path(f.locate())
            if path.is_file():
                total += path.stat().st_size
    return total / 2 ** 20


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--python", default=sys.executable, help="Interpreter of the fresh venv.")
    opts = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        venv = Path(tmp) / "venv"
        subprocess.run([opts.python, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(venv / "bin" / "pip"), "install", "--quiet", str(ROOT)], check=True)
        du = subprocess.run(["du", "-sm", str(venv)], capture_output=True, text=True, check=True)
        version = subprocess.run([str(venv / "bin" / "python"), "--version"], capture_output=True, text=True).stdout
        base = int(du.stdout.split()[0])
        print(f"current: fresh venv ({version.strip()}), `pip install .` (base): {base} MB on disk")
        site = next(venv.glob("lib/python*/site-packages"))
        parts = subprocess.run(["du", "-sm", *map(str, sorted(site.iterdir()))], capture_output=True, text=True,
                               check=True).stdout.split("\n")
        sizes = sorted(((int(mb), Path(path).name) for mb, path in (p.split("\t") for p in parts if p)), reverse=True)
        print("  largest: " + ", ".join(f"{name} {mb} MB" for mb, name in sizes[:LARGEST]))
    prev = closure(PREVIOUS)
    missing = [n for n in PREVIOUS if _name(n) not in prev]
    if missing:
        raise SystemExit(f"not installed here: {', '.join(missing)} (install the [train,test] extras)")
    size = installed_mb(prev)
    print(f"previous: {len(prev)} distributions, {size:.0f} MB as installed here; ratio previous / current "
          f"x{size / base:.1f}")


if __name__ == "__main__":
    main()
