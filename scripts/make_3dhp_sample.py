"""Write the real MPI-INF-3DHP test frames of shared/data (TS1, TS2) in the P-STMO
``data_test_3dhp.npz`` layout, so that ``snappose3d evaluate --dataset 3dhp`` can run on them.

Usage: python scripts/make_3dhp_sample.py test_3dhp_test.npz OUT.npz
"""
import sys

import numpy as np

src, dst = sys.argv[1], sys.argv[2]
z = np.load(src)
data = {}
for i, name in enumerate(z["imgname"]):
    seq = str(name).split("_")[0]
    data[seq] = {"data_2d": z["part"][i:i + 1, :, :2], "data_3d": z["S"][i:i + 1, :, :3] * 1000.0,
                 "valid": np.ones(1)}
np.savez(dst, data=data)
print(f"wrote {dst}: {', '.join(data)}")
