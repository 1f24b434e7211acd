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
SAMPLES = SHARED.parent / "samples"  # the shared samples lie beside the data
# Every skip for want of data says so with this prefix; where the data folder exists, such a
# skip fails the run (pytest_sessionfinish): a test that should run there must not pass silently.
DATA_MISSING = "data missing: "


def need(path: Path, what: str) -> Path:
    """``path``, or a skip naming ``what`` is missing and where it was looked for."""
    if not path.exists():
        pytest.skip(f"{DATA_MISSING}{what} not found at {path} (set SNAPPOSE3D_DATA to the shared/data folder)")
    return path


def pytest_sessionfinish(session, exitstatus):
    if not SHARED.is_dir():
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    reasons = [r.longrepr[2] for r in (reporter.stats.get("skipped", []) if reporter else [])
               if isinstance(r.longrepr, tuple) and DATA_MISSING in r.longrepr[2]]
    if reasons:
        reporter.write_line(f"{len(reasons)} test(s) skipped for want of data although {SHARED} exists "
                            f"(first: {reasons[0]}): failing the run", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.fixture(scope="session", autouse=True)
def one_torch_thread():
    # The test models are tiny: one thread is faster than two, and it keeps the DDP and
    # subprocess tests from oversubscribing a 2-core machine.
    import torch

    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def h36m_dir() -> Path:
    need(H36M / "mocap_expmap", "Human3.6M mocap")
    return H36M


@pytest.fixture(scope="session")
def real_frames(h36m_dir):
    import numpy as np

    path = need(h36m_dir / "real_frames" / "test_h36m_body3d.npz", "Human3.6M real frames")
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    return Path(os.environ.get("SNAPPOSE3D_CACHE", tmp_path_factory.mktemp("cache")))


@pytest.fixture(scope="session")
def test_mocap(h36m_dir, cache_dir):
    from snappose3d.data.readers.h36m import H36MMocap

    return H36MMocap(h36m_dir, subjects=["S9", "S11"], cache_dir=cache_dir)
