"""Model and training configuration, read from TOML files (``snappose3d/configs``)."""
from __future__ import annotations

import dataclasses
import numbers
import sys
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from ..camera import INPUT_NORMS
from ..data.crops import CROP_SIZE
from ..data.synthesis.stream import SynthesisConfig
from ..diffusion.ddim import DDIM

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
# DDIM clips its clean-pose estimate to +-CLIP_M metres (no joint lies farther from the
# pelvis): at the noisiest steps alpha_bar is tiny and an unclipped estimate can explode.
CLIP_M = 1.5
ONNX_CONFIG_KEY = "snappose3d_config"  # the metadata entry of an ONNX export that holds its config
IMAGE_LEVELS = 4  # HRNet strides 4, 8, 16, 32: the paper's L
CONTEXT_CHANNELS = {"pose": 1, "image": IMAGE_LEVELS, "both": 1 + IMAGE_LEVELS}


def _check_number(name: str, value, rule: str, ok) -> None:
    """Config field ``name`` must be a number (not a bool) for which ``ok`` holds; ``rule`` says so in words."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not ok(value):
        raise ValueError(f"{name} must be {rule}, not {value!r}")


def _at_least(name: str, value, low: int) -> None:
    _check_number(name, value, f"an integer >= {low}", lambda v: isinstance(v, numbers.Integral) and v >= low)


@dataclass(frozen=True)
class ModelConfig:
    """The denoiser (or its deterministic twin). ``dim`` is the paper's d."""

    objective: str = "diffusion"  # "diffusion" (denoises; see prediction_type) or "regression" (the twin)
    num_joints: int = 17
    dim: int = 128
    p2c_layers: int = 4
    p2c_heads: int = 8
    j2j_layers: int = 4
    j2j_heads: int = 8
    mlp_ratio: float = 2.0
    dropout: float = 0.0
    # Conditioning (the paper's ablation): "pose" (the 2D pose channel), "image" (the L = 4
    # visual channels alone) or "both". context_channels follows (1, 4 or 5); given, it must match.
    context: str = "pose"
    context_channels: int | None = None
    # The image branch (context "image" or "both"): a timm HRNet, the crop (height, width)
    # in pixels (multiples of 32, the coarsest stride), DCE heads and points per head.
    backbone: str = "hrnet_w32"
    backbone_frozen: bool = True
    image_size: tuple[int, int] = CROP_SIZE
    dce_heads: int = 4
    dce_points: int = 4
    # Hidden joints (a visibility mask) replace their projected 2D by a learned mask token in
    # the pose channel; without it the model needs every joint.
    visibility: bool = False
    # How the 2D input is normalised (camera.INPUT_NORMS): "screen" (the paper's), "person"
    # (centred and scaled on the person's box), "rays" (through the inverse intrinsics) or
    # "crop" (a virtual camera looking at the person, then as "person").
    input_norm: str = "screen"
    pose_scale: float = 3.0  # 3D poses (metres) are multiplied by this inside the model
    # diffusion (ignored by the regression twin)
    train_timesteps: int = 1000
    beta_schedule: str = "squaredcos_cap_v2"
    # What the denoiser predicts: "epsilon" (the noise, as in the paper) or "sample"
    # (the clean pose).
    prediction_type: str = "epsilon"
    # The loss on that target: "mse" (the squared error of every coordinate, in the model's
    # scaled units) or, with prediction_type "sample", "mpjpe" (the mean joint distance in
    # metres, the twin's loss: the point it rewards is the one MPJPE scores).
    diffusion_loss: str = "mse"

    def __post_init__(self) -> None:
        for name in ("num_joints", "dim", "p2c_layers", "p2c_heads", "j2j_layers", "j2j_heads", "train_timesteps"):
            _at_least(f"model.{name}", getattr(self, name), 1)
        _check_number("model.mlp_ratio", self.mlp_ratio, "> 0", lambda v: v > 0)
        _check_number("model.dropout", self.dropout, "in [0, 1)", lambda v: 0 <= v < 1)
        _check_number("model.pose_scale", self.pose_scale, "> 0", lambda v: v > 0)
        if self.input_norm not in INPUT_NORMS:
            raise ValueError(f"model.input_norm must be one of {', '.join(INPUT_NORMS)}, not {self.input_norm!r}")
        if self.prediction_type not in ("epsilon", "sample"):
            raise ValueError(f"model.prediction_type must be 'epsilon' or 'sample', not {self.prediction_type!r}")
        if self.diffusion_loss not in ("mse", "mpjpe"):
            raise ValueError(f"model.diffusion_loss must be 'mse' or 'mpjpe', not {self.diffusion_loss!r}")
        if self.diffusion_loss == "mpjpe" and self.prediction_type != "sample":
            raise ValueError("model.diffusion_loss 'mpjpe' needs prediction_type 'sample' "
                             "(a joint distance of the noise means nothing)")
        if self.objective not in ("diffusion", "regression"):
            raise ValueError(f"model.objective must be 'diffusion' or 'regression', not {self.objective!r}")
        if (self.dim * self.num_joints) % self.p2c_heads:
            raise ValueError("dim * num_joints must be divisible by p2c_heads")
        if self.context not in CONTEXT_CHANNELS:
            raise ValueError(f"model.context must be one of {', '.join(CONTEXT_CHANNELS)}, not {self.context!r}")
        if self.context_channels is None:
            object.__setattr__(self, "context_channels", CONTEXT_CHANNELS[self.context])
        if self.context_channels != CONTEXT_CHANNELS[self.context]:
            raise ValueError(f"model.context {self.context!r} needs context_channels = "
                             f"{CONTEXT_CHANNELS[self.context]}, not {self.context_channels}")
        object.__setattr__(self, "image_size", tuple(int(v) for v in self.image_size))  # TOML gives a list
        if len(self.image_size) != 2 or any(v <= 0 or v % 32 for v in self.image_size):
            raise ValueError(f"model.image_size must be (height, width), multiples of 32, not {self.image_size}")
        if self.dce_heads < 1 or self.dce_points < 1 or self.dim % self.dce_heads:
            raise ValueError(f"model.dce_heads and dce_points must be >= 1 and dim ({self.dim}) divisible by dce_heads")

    @property
    def uses_image(self) -> bool:
        return self.context != "pose"

    @property
    def uses_pose(self) -> bool:
        return self.context != "image"

    def sampler(self, steps: int) -> DDIM:
        """The DDIM sampler of this (diffusion) model with K = ``steps``, in model units."""
        return DDIM(self.train_timesteps, self.beta_schedule, self.prediction_type, CLIP_M * self.pose_scale, steps)


@dataclass(frozen=True)
class TrainConfig:
    """The paper's recipe by default: Adam 6e-4, x0.993 a epoch, batch 128, 50 epochs, flip."""

    epochs: int = 50
    batch_size: int = 128
    lr: float = 6e-4
    lr_decay: float = 0.993
    # Linear warm-up of the learning rate over this many iterations (optimiser updates): Adam's first steps are full
    # size whatever the gradient, which knocks a trained model about when fine-tuning.
    warmup_iterations: int = 0
    flip: bool = True
    frame_stride: int = 1  # an epoch visits every frame_stride-th frame (random phase per epoch)
    val_every: int = 1  # epochs
    val_frames: int = 2000
    val_hypotheses: int = 5
    val_steps: int = 5
    # Joint dropout (models with visibility): this fraction of the training rows hides
    # 1..hide_max_joints random joints; inference accepts up to hide_max_joints hidden.
    hide_fraction: float = 0.0
    hide_max_joints: int = 0
    seed: int = 0
    threads: int = 0  # torch threads per process; 0 = torch's default
    # What --data points to: "mocap" (the Human3.6M mocap folder, placed and projected through
    # its 4 cameras), "mixed" (the same folder's training subjects and the Bandai clips
    # (--bandai), with new bodies, cameras and 2D noise per sample: snappose3d.data.synthesis.stream)
    # or "images" (an image dataset in the H36M-Toolbox layout, see snappose3d.data.readers.images),
    # whose annot/h36m_<split>.pkl files give the training and validation frames.
    data: str = "mocap"
    samples_per_epoch: int = 64000  # "mixed": samples drawn per epoch
    train_split: str = "train"
    val_split: str = "validation"
    layout: str = "h36m"  # joint order of an image dataset's records (e.g. "3dhp")
    workers: int = 2  # data-loader processes reading and cropping images

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "frame_stride", "val_every", "val_frames", "val_hypotheses", "val_steps",
                     "samples_per_epoch"):
            _at_least(f"train.{name}", getattr(self, name), 1)
        for name in ("warmup_iterations", "hide_max_joints", "seed", "threads", "workers"):
            _at_least(f"train.{name}", getattr(self, name), 0)
        _check_number("train.lr", self.lr, "> 0", lambda v: v > 0)
        _check_number("train.lr_decay", self.lr_decay, "in (0, 1]", lambda v: 0 < v <= 1)
        _check_number("train.hide_fraction", self.hide_fraction, "in [0, 1]", lambda v: 0 <= v <= 1)
        if self.data not in ("mocap", "mixed", "images"):
            raise ValueError(f"train.data must be 'mocap', 'mixed' or 'images', not {self.data!r}")
        if self.samples_per_epoch < self.batch_size:
            raise ValueError(f"train.samples_per_epoch ({self.samples_per_epoch}) must be at least one batch "
                             f"(train.batch_size {self.batch_size})")
        if self.hide_max_joints < 0 or (self.hide_fraction > 0) != (self.hide_max_joints > 0):
            raise ValueError("train.hide_fraction and train.hide_max_joints must both be set (> 0) or both be 0")


@dataclass(frozen=True)
class Config:
    name: str
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    synthesis: SynthesisConfig = field(default_factory=SynthesisConfig)  # train.data = "mixed"

    def __post_init__(self) -> None:
        if self.train.hide_max_joints and not self.model.visibility:
            raise ValueError("joint dropout (train.hide_*) needs model.visibility = true")
        if self.train.hide_max_joints >= self.model.num_joints:
            raise ValueError("train.hide_max_joints must leave at least one joint visible")
        if self.model.uses_image and self.train.data != "images":
            raise ValueError(f"model.context {self.model.context!r} needs images: set train.data = 'images'")
        if self.train.data == "mixed" and not (self.model.visibility and self.train.hide_max_joints):
            raise ValueError("train.data = 'mixed' hides joints outside the image: it needs model.visibility = true "
                             "and train.hide_max_joints > 0")
        if self.train.data == "images" and self.model.input_norm != "screen":
            raise ValueError("image datasets are read screen-normalised (the image branch's crops follow that 2D): "
                             "set model.input_norm = 'screen'")
        if self.train.data == "mocap" and self.model.input_norm in ("person", "crop") and self.train.hide_max_joints:
            raise ValueError(f"model.input_norm {self.model.input_norm!r} normalises on the visible joints, which joint "
                             "dropout on train.data = 'mocap' does not know of: train it on 'mixed' data")
        if self.model.uses_image and self.model.visibility:
            raise ValueError("the image branch samples features at every joint: it takes no visibility mask")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Config":
        if not isinstance(d, dict):
            raise ValueError(f"bad config: expected a table (JSON object), not a {type(d).__name__}")
        for section in ("model", "train", "synthesis"):
            if not isinstance(d.get(section, {}), dict):
                raise ValueError(f"bad config: [{section}] must be a table, not a {type(d[section]).__name__}")
        try:
            return cls(name=d.get("name", "unnamed"), model=ModelConfig(**d.get("model", {})),
                       train=TrainConfig(**d.get("train", {})),
                       synthesis=SynthesisConfig.from_dict(d.get("synthesis", {})))
        except TypeError as exc:
            raise ValueError(f"bad config: {exc}") from exc


def load_config(name_or_path: str | Path) -> Config:
    """A shipped config by name (a file of :data:`CONFIG_DIR`: ``general``, ``general_twin``,
    ``paper``, ``cpu``, ...; an unknown name's error lists them) or a TOML file path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = CONFIG_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        known = ", ".join(p.stem for p in sorted(CONFIG_DIR.glob("*.toml")))
        raise FileNotFoundError(f"config not found: {name_or_path} (shipped: {known})")
    with path.open("rb") as fh:
        d = tomllib.load(fh)
    d.setdefault("name", path.stem)
    return Config.from_dict(d)
