import os
from pathlib import Path

import pytest

# The model section of a config small enough to train in seconds, for tests that write a TOML.
TINY_MODEL_TOML = """[model]
dim = 8
p2c_layers = 1
j2j_layers = 1
p2c_heads = 1
j2j_heads = 1
train_timesteps = 100
"""

SHARED = Path(os.environ.get("SNAPPOSE3D_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))
H36M = SHARED / "h36m"


@pytest.fixture(scope="session", autouse=True)
def one_torch_thread():
    # The test models are tiny: one thread is faster than two, and it keeps the DDP and
    # subprocess tests from oversubscribing a 2-core machine.
    import torch

    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def h36m_dir() -> Path:
    if not (H36M / "mocap_expmap").is_dir():
        pytest.skip(f"Human3.6M data not found at {H36M} (set SNAPPOSE3D_DATA to the shared/data folder)")
    return H36M


@pytest.fixture(scope="session")
def real_frames(h36m_dir):
    import numpy as np

    path = h36m_dir / "real_frames" / "test_h36m_body3d.npz"
    if not path.is_file():
        pytest.skip(f"real frames not found: {path}")
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    return Path(os.environ.get("SNAPPOSE3D_CACHE", tmp_path_factory.mktemp("cache")))


@pytest.fixture(scope="session")
def test_mocap(h36m_dir, cache_dir):
    from snappose3d.data.h36m import H36MMocap

    return H36MMocap(h36m_dir, subjects=["S9", "S11"], cache_dir=cache_dir)
