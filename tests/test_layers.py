"""The package's layers: a module imports nothing from a layer above its own, and the three
siblings (training, evaluation, inference) do not import each other. Every import counts,
those inside functions and under TYPE_CHECKING too."""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "snappose3d"
BOTTOM = {"skeleton", "camera", "metrics", "aggregation", "checks", "files", "figures", "motion", "smoothing", "provenance",
          "diffusion", "data", "floor", "world", "contacts"}
LAYERS = {**{name: 0 for name in BOTTOM}, "models": 1, "training": 2, "evaluation": 2, "inference": 2,
          "cli": 3, "__init__": 3}
SIBLINGS = 2


def _imports(path: Path, root: Path) -> set[str]:
    """The modules of the package at ``root`` that ``path`` imports, as absolute names."""
    package = list(path.relative_to(root.parent).with_suffix("").parts[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == root.name}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1])
                # "from .. import checks" imports the module <package>.checks
                found |= {f"{base}.{node.module}"} if node.module else {f"{base}.{a.name}" for a in node.names}
            elif node.module and node.module.split(".")[0] == root.name:
                found.add(node.module)
    return found


def _violations(root: Path) -> list[str]:
    wrong = []
    for path in sorted(root.rglob("*.py")):
        unit = path.stem if path.parent == root else path.relative_to(root).parts[0]
        if unit not in LAYERS:
            wrong.append(f"{path.relative_to(root)}: outside the known layers (add {unit!r} to LAYERS)")
            continue
        for module in _imports(path, root):
            target = module.split(".")[1] if "." in module else "__init__"
            if target != unit and (LAYERS[target] > LAYERS[unit] or LAYERS[target] == LAYERS[unit] == SIBLINGS):
                wrong.append(f"{path.relative_to(root)} imports {module}")
    return wrong


def test_imports_go_down_the_layers():
    wrong = _violations(PACKAGE)
    assert not wrong, "\n".join(wrong)


def test_the_checker_sees_wrong_imports(tmp_path):
    root = tmp_path / "snappose3d"
    for name, text in {"skeleton.py": "", "data/__init__.py": "", "data/h36m.py": "from ..inference.api import X\n",
                       "models/__init__.py": "", "models/lifter.py": "from .. import skeleton\n",
                       "training/__init__.py": "", "training/trainer.py": "import snappose3d.evaluation.core\n",
                       "evaluation/__init__.py": "", "evaluation/core.py": "from ..models import lifter\n",
                       "inference/__init__.py": "", "inference/api.py": "def f():\n    from ..cli import main\n"}.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    assert sorted(_violations(root)) == ["data/h36m.py imports snappose3d.inference.api",
                                         "inference/api.py imports snappose3d.cli",
                                         "training/trainer.py imports snappose3d.evaluation.core"]


# Seams inside a layer: a subpackage imports none of the modules named beside it.
SEAMS = {
    "data/readers": ("snappose3d.data.synthesis",),
    "data/rows.py": ("snappose3d.data.readers", "snappose3d.data.synthesis"),
    "data/crops.py": ("snappose3d.data.readers", "snappose3d.data.synthesis"),
    "data/bodies.py": ("snappose3d.data.readers", "snappose3d.data.synthesis"),
    # detection and outputs sit under the API and predict, beside each other: they share only
    # the inference package's defaults, its media reading and its ONNX Runtime session.
    "inference/detection": ("snappose3d.inference.outputs", "snappose3d.inference.api", "snappose3d.inference.predict",
                            "snappose3d.inference.batch", "snappose3d.inference.lift_file", "snappose3d.inference.urls"),
    "inference/outputs": ("snappose3d.inference.detection", "snappose3d.inference.api", "snappose3d.inference.predict",
                          "snappose3d.inference.batch", "snappose3d.inference.lift_file", "snappose3d.inference.urls"),
}


def _seam_violations(root: Path) -> list[str]:
    wrong = []
    for unit, forbidden in SEAMS.items():
        paths = [root / unit] if unit.endswith(".py") else sorted((root / unit).rglob("*.py"))
        for path in paths:
            for module in _imports(path, root):
                if any(module == f or module.startswith(f + ".") for f in forbidden):
                    wrong.append(f"{path.relative_to(root)} imports {module}")
    return wrong


def test_subpackages_keep_their_seams():
    assert (PACKAGE / "data" / "readers").is_dir() and (PACKAGE / "inference" / "detection").is_dir()
    wrong = _seam_violations(PACKAGE)
    assert not wrong, "\n".join(wrong)


def test_the_seam_checker_sees_wrong_imports(tmp_path):
    root = tmp_path / "snappose3d"
    for name, text in {"data/readers/h36m.py": "from ..synthesis.views import sample_views\n",
                       "data/readers/bvh.py": "from ..rows import Rows\n",
                       "data/rows.py": "", "data/crops.py": "", "data/bodies.py": "",
                       "inference/detection/detect.py": "def f():\n    from ..outputs import sinks\n",
                       "inference/outputs/sinks.py": "from ..media import Frame\nfrom .. import FALLBACK_FPS\n"}.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    assert sorted(_seam_violations(root)) == ["data/readers/h36m.py imports snappose3d.data.synthesis.views",
                                              "inference/detection/detect.py imports snappose3d.inference.outputs"]
