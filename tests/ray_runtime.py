"""A runtime for the Ray test's workers (importable by them: tests/ is on their PYTHONPATH):
the CLI's model and detector, with a detector that kills its own process at frame 2 of a
video the first time (fault injection at a chosen point, marked by a file)."""
import os
import signal
from pathlib import Path

from snappose3d.inference.batch import default_runtime


class KillOnce:
    def __init__(self, detector, marker: Path):
        self.detector, self.marker = detector, Path(marker)

    @property
    def dropped(self) -> int:
        return self.detector.dropped

    def __call__(self, image, index, name):
        if index == 2 and name.startswith("walk:") and not self.marker.exists():
            self.marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)  # mid-video: frames 0-1 streamed, the MP4 half written
        return self.detector(image, index, name)


def killing_runtime(marker: str, threads: int):
    model, detector = default_runtime(None, 20, threads)
    return model, KillOnce(detector, Path(marker))
