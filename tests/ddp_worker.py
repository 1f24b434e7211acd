"""Run under torchrun by test_training: a few DDP steps on synthetic data; each rank saves its weights."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from safetensors.torch import save_file  # noqa: E402

from snappose3d.models.config import Config, ModelConfig, TrainConfig  # noqa: E402
from snappose3d.training.trainer import train  # noqa: E402
from synthetic import synthetic_arrays  # noqa: E402

out = Path(sys.argv[1])
cfg = Config("ddp", ModelConfig(dim=8, p2c_layers=1, j2j_layers=1, p2c_heads=1, j2j_heads=1, train_timesteps=100),
             TrainConfig(epochs=1, batch_size=32, val_frames=16, val_hypotheses=2, val_steps=2, threads=1))
lifter = train(cfg, data=None, out=out, arrays=synthetic_arrays(256), max_iterations=4)
rank = int(__import__("os").environ["RANK"])
save_file({k: v.contiguous() for k, v in lifter.state_dict().items()}, str(out / f"rank{rank}.safetensors"))
