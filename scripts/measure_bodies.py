"""Print the segment lengths (metres, left/right averaged) of the real bodies in shared/data,
in ``bodies.SEGMENT_NAMES`` order: the source of ``bodies.REFERENCE_BODIES``.

Usage: python scripts/measure_bodies.py [--data ../shared/data]
"""
import argparse
from pathlib import Path

import numpy as np

from snappose3d.data.readers.bandai import load_bandai, raw_h36m_joints
from snappose3d.data.bodies import SEGMENT_NAMES, segment_lengths
from snappose3d.skeleton import bone_lengths, convert

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("--data", type=Path, default=Path("../shared/data"))
data = ap.parse_args().data
print("body", *SEGMENT_NAMES)
with np.load(data / "h36m/real_frames/test_h36m_body3d.npz") as z:
    for name, s in zip(z["imgname"], z["S"]):
        print("h36m_" + Path(str(name)).name.split("_")[0], *segment_lengths(bone_lengths(s[:, :3])).round(3))
for split in ("train", "test"):
    with np.load(data / f"3dhp/real_frames/test_3dhp_{split}.npz") as z:
        for name, s in zip(z["imgname"], z["S"]):
            # 3DHP's neck and head joints are not ours: those two segments are replaced by H36M's means.
            print("3dhp_" + str(name).split("_")[0], *segment_lengths(bone_lengths(convert(s[:, :3], "3dhp"))).round(3),
                  "(neck, head not used)")
clip = load_bandai(data / "bandai_motion_1", contents=["walk"])[0]
print("bandai", *segment_lengths(bone_lengths(raw_h36m_joints(clip)[0])).round(3), "(limbs used)")
