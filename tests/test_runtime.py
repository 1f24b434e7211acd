"""The base install's runtime: predict, lift and demo run without torch or the other
training packages; a torch checkpoint without them is a clear error naming the extra."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PHOTO = ROOT / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"
TRAIN_ONLY = ("torch", "torchvision", "timm", "diffusers", "safetensors", "h5py", "onnx", "mediapipe")

# Runs in a fresh interpreter in which the training packages cannot be imported (as on a
# base install), then reports which of them ended up loaded.
PRELUDE = f"""
import sys
BLOCKED = {TRAIN_ONLY!r}
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
sys.meta_path.insert(0, Block())
"""


def _run(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", PRELUDE + code, *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)


def test_predict_demo_and_lift_without_torch(tmp_path):
    res = _run("""
import json
from snappose3d.cli import main
import numpy as np
for argv in (["predict", sys.argv[1], "--out", sys.argv[2]], ["demo", "--out", sys.argv[2]]):
    try:
        main(argv)
    except SystemExit as exc:
        assert exc.code in (0, None), exc.code
from snappose3d import SnapPose3D
out = SnapPose3D.load().lift(np.load(sys.argv[3])["keypoints_2d"][:1], image_size=(1000, 1002))
loaded = sorted({m.split(".")[0] for m in sys.modules} & set(BLOCKED))
print(json.dumps({"loaded": loaded, "shape": list(out.pose_3d.shape)}))
""", str(PHOTO), str(tmp_path), str(ROOT / "snappose3d" / "assets" / "demo_h36m.npz"))
    assert res.returncode == 0, res.stderr[-3000:]
    report = json.loads(res.stdout.strip().splitlines()[-1])
    assert report == {"loaded": [], "shape": [1, 17, 3]}
    doc = json.loads((tmp_path / f"{PHOTO.stem}.json").read_text())
    assert len(doc["frames"][0]["people"]) == 2
    assert (tmp_path / "demo.json").is_file() and (tmp_path / f"{PHOTO.stem}.png").is_file()


def test_torch_checkpoint_without_torch_names_the_extra():
    res = _run("""
from snappose3d import SnapPose3D
from snappose3d.inference.api import DEFAULT_WEIGHTS
try:
    SnapPose3D.load(DEFAULT_WEIGHTS)
except ImportError as exc:
    print("ERROR", exc)
""")
    assert res.returncode == 0, res.stderr[-3000:]
    assert "ERROR" in res.stdout and "snappose3d[train]" in res.stdout and "safetensors" in res.stdout
