"""Mutation testing of snappose3d's core with mutmut 3 (issue #29, item 1).

Exact command line (from the repository root, after ``pip install -e .[mutation]``)::

    nice -n 10 python scripts/mutation.py --max-children 1

    # one or a few modules only (the others keep their last results in results.json):
    nice -n 10 python scripts/mutation.py --max-children 1 --modules skeleton metrics

Each module is mutated alone, in its own scratch copy of the package and the tests
(``--work``, default ``/tmp/snappose3d-mutation/<module>``), and only the test files mapped to
it in ``MODULES`` run against its mutants, so that a run is fast. mutmut's own config is
written into the scratch copy's ``pyproject.toml`` (``[tool.mutmut]``): the repository's is not
touched and holds no mutmut section. The data-dependent tests are skipped
(``SNAPPOSE3D_DATA`` points at a missing folder unless ``--data`` is given). The parts that
need a model file to run at all (``NOT_MUTATED``: blazepose's ``BlazePose`` class and
``_outputs``, which drive the LiteRT interpreters) get mutmut's ``# pragma: no mutate block``
in the scratch copy only, so that only the pure-numpy pre- and post-processing is mutated.

Writes ``docs/results/mutation/results.json`` and ``results.md``: per module the mutants,
killed, survived, timeout and other counts and the percentage killed; then every surviving
mutant with file:line and the mutation, annotated from ``annotations.json`` (beside the
results; {mutant key: "killed by <test>" | "equivalent: <reason>"}); an unannotated survivor
reads "survived, not yet killed". ``baseline.json`` (beside the results; an earlier
results.json, kept from the first run) gives the mutants that the tests as they were before
issue #29 left alive: those killed now are listed as killed by the module's new test file
(the only change between the runs). Annotations "killed by" are listed with their status in
this run, so that every claim is checked by every run.
"""
from __future__ import annotations

import argparse
import ast
import datetime
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "mutation"

# module name -> (source file, the test files that exercise it). Found with
# ``grep -l <module> tests/*.py``, then cut to the files that test the module directly (a
# file that only imports it for fixtures adds time and no kills). Files not present are skipped.
MODULES: dict[str, tuple[str, list[str]]] = {
    "skeleton": ("snappose3d/skeleton.py", ["tests/test_skeleton.py", "tests/test_skeleton_values.py"]),
    "camera": ("snappose3d/camera.py", ["tests/test_camera.py", "tests/test_camera_values.py"]),
    "metrics": ("snappose3d/metrics.py", ["tests/test_metrics.py", "tests/test_metrics_values.py"]),
    "aggregation": ("snappose3d/aggregation.py", ["tests/test_aggregation.py", "tests/test_aggregation_values.py"]),
    "checks": ("snappose3d/checks.py", ["tests/test_checks_values.py", "tests/test_inputs.py"]),
    "smoothing": ("snappose3d/smoothing.py", ["tests/test_smoothing.py", "tests/test_smoothing_values.py",
                                                "tests/test_contacts.py"]),
    "motion": ("snappose3d/motion.py", ["tests/test_motion.py", "tests/test_motion_values.py"]),
    "ddim": ("snappose3d/diffusion/ddim.py", ["tests/test_ddim.py", "tests/test_ddim_values.py"]),
    "sampler": ("snappose3d/diffusion/sampler.py", ["tests/test_lifter.py", "tests/test_sampler_values.py"]),
    "yolox": ("snappose3d/inference/detection/yolox.py", ["tests/test_yolox_values.py"]),
    "blazepose": ("snappose3d/inference/detection/blazepose.py", ["tests/test_blazepose_values.py"]),
    "tracking": ("snappose3d/inference/detection/tracking.py", ["tests/test_tracking.py", "tests/test_tracking_values.py"]),
}
# Functions of a module left out of its mutation: the parts that need a model file (ONNX or
# LiteRT) to run at all, which the issue leaves out ("pre- and post-processing ... that need
# no model file"). Names of functions or classes (top level, or "Class.method"); in the scratch
# copy their header line gets mutmut's ``# pragma: no mutate block``, which skips the whole
# definition (the repository's source is not touched). yolox needs none: its tests replace the
# ONNX session, so that all of it, decoding and NMS included, runs without the model.
NOT_MUTATED: dict[str, list[str]] = {
    # the LiteRT interpreters: BlazePose's methods all run a model (or only call those that do)
    "blazepose": ["BlazePose", "_outputs"],
}

# Tests of a mapped file left out of a module's mutation runs (pytest --deselect): the lifter's
# training sanity checks (a tiny model overfitting one pose) take 16 to 18 s each, which every
# mutant of the sampler would pay; tests/test_sampler_values.py checks the loss and the sampler
# directly instead.
DESELECT: dict[str, list[str]] = {
    "sampler": ["tests/test_lifter.py::test_tiny_diffusion_overfits_one_pose",
                "tests/test_lifter.py::test_tiny_twin_overfits"],
}

KILLED, SURVIVED, TIMEOUT = "killed", "survived", "timeout"


def mutmut_config(source: str, tests: list[str], deselect: list[str] | None = None) -> str:
    def toml_list(items):
        return "[" + ", ".join(json.dumps(i) for i in items) + "]"
    extra = [a for t in deselect or [] for a in ("--deselect", t)]
    return (
        "\n[tool.mutmut]\n"
        'source_paths = ["snappose3d"]\n'
        f"only_mutate = {toml_list([source])}\n"
        f"pytest_add_cli_args_test_selection = {toml_list(tests)}\n"
        f"pytest_add_cli_args = {toml_list(['-p', 'no:cacheprovider', '-x', '-q', *extra])}\n"
        "use_git_change_detection = false\n"
        "use_setproctitle = false\n"
        # mutmut's timeout is 15 x the covering tests' own time + 1 s; on a machine shared with
        # a training run a quick test (a few ms) plus a late import can pass 1 s, which reports a
        # mutant its tests do fail as a timeout: 10 s more leaves only real hangs.
        "timeout_constant = 10.0\n"
    )


def prepare(work: Path, source: str, tests: list[str], names: list[str] | None = None,
            deselect: list[str] | None = None) -> None:
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "snappose3d", work / "snappose3d", ignore=ignore)
    shutil.copytree(ROOT / "tests", work / "tests", ignore=ignore)
    text = (ROOT / "pyproject.toml").read_text()
    text = re.sub(r"\n\[tool\.mutmut\].*?(?=\n\[|\Z)", "", text, flags=re.S)  # none there; in case
    (work / "pyproject.toml").write_text(text + mutmut_config(source, tests, deselect))
    if names:
        path = work / source
        path.write_text(exclude(path.read_text(), names))


PRAGMA = "  # pragma: no mutate block"


def exclude(text: str, names: list[str]) -> str:
    """``text`` with mutmut's block pragma on the header line (the one ending in ``:``) of each
    function or class named: mutmut then makes no mutant in it. Line numbers are kept."""
    tree, lines = ast.parse(text), text.splitlines()
    found: dict[str, ast.AST] = {}

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                found.setdefault(prefix + child.name, child)
                visit(child, prefix + child.name + ".")
    visit(tree, "")
    for name in names:
        node = found.get(name)
        if node is None:
            raise SystemExit(f"NOT_MUTATED: no function or class {name!r} in the source")
        # the header ends on the last line before the body's first statement that ends in ':'
        i = node.body[0].lineno - 2
        while i >= node.lineno - 1 and not lines[i].rstrip().endswith(":"):
            i -= 1
        if i < node.lineno - 1 or "#" in lines[i]:
            raise SystemExit(f"NOT_MUTATED: cannot find {name!r}'s header line (or it has a comment)")
        lines[i] = lines[i].rstrip() + PRAGMA
    return "\n".join(lines) + "\n"


_COLLECT = r"""
import json, sys
from pathlib import Path
from mutmut.mutation.data import SourceFileMutationData
from mutmut.mutation.diff_apply import get_diff_for_mutant
path = Path(sys.argv[1])
m = SourceFileMutationData(path=path)
m.load()
out = {}
for key, code in m.exit_code_by_key.items():
    try:
        diff = get_diff_for_mutant(key, path=path) if code != 1 and code != 3 or key in sys.argv[2:] else ""
    except Exception as exc:  # a diff is a report's detail, never a reason to lose the counts
        diff = f"(no diff: {exc})"
    out[key] = {"exit_code": code, "diff": diff}
print(json.dumps(out))
"""


def function_spans(source_text: str) -> dict[str, tuple[int, int]]:
    """{"name" or "Class.name": (first line, last line)} of every function of a module."""
    spans: dict[str, tuple[int, int]] = {}

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                spans.setdefault(prefix + child.name, (child.lineno, child.end_lineno))
                visit(child, prefix + child.name + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
    visit(ast.parse(source_text), "")
    return spans


def locate(key: str, diff: str, lines: list[str], spans: dict[str, tuple[int, int]]) -> tuple[int | None, str]:
    """The line of the original file that ``key``'s mutation changes, and a one-line summary."""
    name = key.split(".")[-1]
    name = re.sub(r"__mutmut_\d+$", "", name)
    if name.startswith("x\u01c1"):  # a method: x<sep>Class<sep>method
        name = ".".join(name[2:].split("\u01c1"))
    elif name.startswith("x_"):
        name = name[2:]
    removed = [ln[1:] for ln in diff.splitlines() if ln.startswith("-") and not ln.startswith("---")]
    added = [ln[1:] for ln in diff.splitlines() if ln.startswith("+") and not ln.startswith("+++")]
    summary = " / ".join(f"{a.strip()} -> {b.strip()}" for a, b in zip(removed, added)) or diff.strip()[:200]
    if len(removed) != len(added):
        summary = "; ".join(["- " + r.strip() for r in removed] + ["+ " + a.strip() for a in added])
    lo, hi = spans.get(name, (1, len(lines)))
    if removed:
        target = removed[0].strip()
        for i in range(lo - 1, min(hi, len(lines))):
            if lines[i].strip() == target:
                return i + 1, summary
    return lo, summary


def run_module(name: str, args) -> dict:
    source, tests = MODULES[name]
    present = [t for t in tests if (ROOT / t).is_file()]
    missing = sorted(set(tests) - set(present))
    if not present:  # mutmut would run the whole test suite
        raise SystemExit(f"[{name}] none of its test files is present: {' '.join(tests)}")
    work = Path(args.work) / name
    prepare(work, source, present, NOT_MUTATED.get(name), DESELECT.get(name))
    env = dict(os.environ, SNAPPOSE3D_DATA=args.data, PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "mutmut", "run", "--max-children", str(args.max_children)]
    print(f"[{name}] {' '.join(cmd)}  (tests: {' '.join(present)})", flush=True)
    start = time.time()
    log = work / "mutmut.log"
    with log.open("w") as fh:
        rc = subprocess.run(cmd, cwd=work, env=env, stdout=fh, stderr=subprocess.STDOUT).returncode
    seconds = time.time() - start
    annotations = load_annotations()
    collected = subprocess.run([sys.executable, "-c", _COLLECT, source, *annotations], cwd=work, env=env,
                               capture_output=True, text=True)
    if collected.returncode != 0:
        tail = log.read_text()[-3000:]
        raise SystemExit(f"[{name}] mutmut run failed (rc {rc}); log {log}:\n{tail}\n{collected.stderr[-2000:]}")
    data = json.loads(collected.stdout)
    from mutmut.stats import status_by_exit_code  # noqa: E402 (needs no config)

    text = (ROOT / source).read_text()
    lines, spans = text.splitlines(), function_spans(text)
    mutants = []
    for key, v in sorted(data.items(), key=lambda kv: _natural(kv[0])):
        status = status_by_exit_code[v["exit_code"]]
        line, summary = locate(key, v["diff"], lines, spans) if v["diff"] else (None, "")
        mutants.append({"key": key, "status": status, "line": line, "mutation": summary, "diff": v["diff"]})
    counts: dict[str, int] = {}
    for m in mutants:
        counts[m["status"]] = counts.get(m["status"], 0) + 1
    total = len(mutants)
    print(f"[{name}] {total} mutants, {counts} in {seconds:.0f} s (rc {rc})", flush=True)
    return {"module": name, "source": source, "tests": present, "tests_missing": missing, "mutants": total,
            "counts": counts, "killed_percent": round(100.0 * counts.get(KILLED, 0) / total, 1) if total else None,
            "seconds": round(seconds), "mutmut_rc": rc, "details": mutants,
            "date": datetime.date.today().isoformat()}


def _natural(key: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", key)]


def load_annotations() -> dict[str, str]:
    path = OUT / "annotations.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def write_report(results: dict[str, dict]) -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    annotations = load_annotations()
    (OUT / "results.json").write_text(json.dumps(
        {"tool": "mutmut 3.10.0", "command": "nice -n 10 python scripts/mutation.py --max-children 1",
         "modules": results}, indent=1) + "\n")
    md = ["# Mutation testing of the core (mutmut 3.10.0)", "",
          "Made by `nice -n 10 python scripts/mutation.py --max-children 1` (see its docstring). Each module's",
          "mutants run against the mapped test files only (below). `% killed` = killed / mutants; a timeout",
          "is listed apart and not counted as killed.", "",
          "| module | tests | mutants | killed | survived | timeout | other | % killed |",
          "|---|---|---:|---:|---:|---:|---:|---:|"]
    for name in MODULES:
        r = results.get(name)
        if r is None:
            md.append(f"| {name} | | not run | | | | | |")
            continue
        c = r["counts"]
        other = r["mutants"] - c.get(KILLED, 0) - c.get(SURVIVED, 0) - c.get(TIMEOUT, 0)
        tests = ", ".join(Path(t).name for t in r["tests"])
        md.append(f"| {name} | {tests} | {r['mutants']} | {c.get(KILLED, 0)} | {c.get(SURVIVED, 0)} | "
                  f"{c.get(TIMEOUT, 0)} | {other} | {r['killed_percent']} |")
    md += [""] + [f"{name}: without {', '.join(f'`{t}`' for t in tests)} (slow training checks, see DESELECT)."
                  for name, tests in DESELECT.items() if name in results]
    md += [f"{name}: only the functions that need no model file are mutated; left out: "
           f"{', '.join(f'`{n}`' for n in names)} (see NOT_MUTATED)." for name, names in NOT_MUTATED.items()
           if name in results]
    md += ["", "## Survivors", "",
           "Every mutant not killed, with the line of the original file it changes. \"equivalent\" means",
           "it cannot change any observable behaviour; \"survived, not yet killed\" that no test tells it",
           "apart yet although one could.", ""]
    for name in MODULES:
        r = results.get(name)
        if r is None:
            md += [f"### {name}", "", "not run", ""]
            continue
        md += [f"### {name} ({r['source']})", ""]
        left = [m for m in r["details"] if m["status"] != KILLED]
        if not left:
            md += ["none", ""]
        for m in left:
            note = annotations.get(m["key"], "survived, not yet killed")
            if note.startswith("killed by"):
                note = f"STILL {m['status'].upper()} although annotated: {note}"
            md.append(f"- `{r['source']}:{m['line']}` {m['status']}: `{_md(m['mutation'])}` ({m['key']}): {note}")
        md.append("")
    md += ["## Killed by the new tests", "",
           "Mutants that survived (or had no test) in the first run (`baseline.json`) and are killed now:",
           "the new test files are the only change between the two runs.", ""]
    base_path = OUT / "baseline.json"
    baseline = json.loads(base_path.read_text())["modules"] if base_path.is_file() else {}
    for name in MODULES:
        r = results.get(name)
        if r is None:
            continue
        before = {m["key"]: m for m in baseline.get(name, {}).get("details", [])}
        new = [t for t in r["tests"] if t.endswith("_values.py")]
        if before:
            b = baseline[name]
            md.append(f"### {name}: first run {b['mutants']} mutants, {b['counts'].get(KILLED, 0)} killed "
                      f"({b['killed_percent']} %) with {', '.join(b['tests'])}")
            md.append("")
        for m in r["details"]:
            old = before.get(m["key"])
            if old and old["status"] != KILLED and m["status"] == KILLED:
                md.append(f"- `{r['source']}:{old['line']}` was {old['status']}: `{_md(old['mutation'])}` "
                          f"({m['key']}): killed by {', '.join(new) or 'the mapped tests'}")
        if before:
            md.append("")
        for m in r["details"]:
            note = annotations.get(m["key"], "")
            if note.startswith("killed by"):
                md.append(f"- `{r['source']}:{m['line']}` now {m['status']}: `{_md(m['mutation'])}` "
                          f"({m['key']}): {note}")
    (OUT / "results.md").write_text("\n".join(md) + "\n")


def _md(s: str) -> str:
    return s.replace("`", "'").replace("|", "\\|")[:240]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--modules", nargs="*", default=list(MODULES), choices=list(MODULES))
    ap.add_argument("--max-children", type=int, default=1, help="mutmut's parallel workers (default 1)")
    ap.add_argument("--work", default="/tmp/snappose3d-mutation", help="scratch folder (default %(default)s)")
    ap.add_argument("--data", default="/nonexistent-snappose3d-data",
                    help="SNAPPOSE3D_DATA for the tests (default: a missing folder, data tests skip)")
    ap.add_argument("--report-only", action="store_true", help="rewrite results.md from results.json")
    args = ap.parse_args()
    previous = OUT / "results.json"
    results = json.loads(previous.read_text())["modules"] if previous.is_file() else {}
    if not args.report_only:
        for name in args.modules:
            results[name] = run_module(name, args)
            write_report(results)  # after every module: a long run reports what it has done
    write_report(results)


if __name__ == "__main__":
    main()
