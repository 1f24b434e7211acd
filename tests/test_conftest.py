"""The suite's own guard: where the shared data exists, a skip for want of data fails the run."""
import subprocess
import sys
from pathlib import Path

import conftest

TEST = '''
from pathlib import Path
from conftest import need

def test_needs_a_file():
    need(Path("{missing}"), "a file")
'''


def _run(tmp_path: Path, data: Path) -> subprocess.CompletedProcess:
    (tmp_path / "conftest.py").write_text(Path(conftest.__file__).read_text())
    (tmp_path / "test_needs.py").write_text(TEST.format(missing=tmp_path / "absent.npz"))
    env = {"SNAPPOSE3D_DATA": str(data), "PATH": "/usr/bin:/bin"}
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_needs.py"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)


def test_a_data_skip_fails_the_run_where_the_data_folder_exists(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    res = _run(tmp_path, data)
    assert res.returncode == 1, res.stdout
    assert "1 test(s) skipped for want of data although" in res.stdout
    assert "data missing: a file not found at" in res.stdout


def test_a_data_skip_is_only_a_skip_without_the_data_folder(tmp_path):
    res = _run(tmp_path, tmp_path / "no_such_folder")
    assert res.returncode == 0, res.stdout
    assert "1 skipped" in res.stdout
