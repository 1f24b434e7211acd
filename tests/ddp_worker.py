"""Run under torchrun by test_training: DDP steps on synthetic data; each rank saves its
weights (rank<R>.safetensors) and the run files it replaced (writes_rank<R>.txt).

    ddp_worker.py OUT [--epochs N] [--max-iterations N (0: whole epochs)] [--resume] [--device D]
"""
import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from safetensors.torch import save_file  # noqa: E402

from snappose3d.models.config import Config, ModelConfig, TrainConfig  # noqa: E402
from snappose3d.training.trainer import train  # noqa: E402
from synthetic import synthetic_rows  # noqa: E402

parser = argparse.ArgumentParser()
parser.add_argument("out", type=Path)
parser.add_argument("--epochs", type=int, default=1)
parser.add_argument("--max-iterations", type=int, default=4)
parser.add_argument("--resume", action="store_true")
parser.add_argument("--device", default="cpu")
args = parser.parse_args()

# Every run file is written to a temporary name and renamed into place (snappose3d.files):
# recording the renames shows which rank wrote what.
replaced, original_replace = [], os.replace


def recording_replace(src, dst, *a, **k):
    replaced.append(Path(dst).name)
    return original_replace(src, dst, *a, **k)


os.replace = recording_replace
cfg = Config("ddp", ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100),
             TrainConfig(epochs=args.epochs, batch_size=32, val_frames=16, val_hypotheses=2, val_steps=2, threads=1))
lifter = train(cfg, data=None, out=args.out, rows=synthetic_rows(256), resume=args.resume,
               max_iterations=args.max_iterations or None, device=args.device)
os.replace = original_replace
rank = int(os.environ["RANK"])
save_file({k: v.detach().cpu().contiguous() for k, v in lifter.state_dict().items()},
          str(args.out / f"rank{rank}.safetensors"))
(args.out / f"writes_rank{rank}.txt").write_text("".join(f"{name}\n" for name in replaced))
