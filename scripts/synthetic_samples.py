"""Draw a few synthetic renders with their 2D joints, and the crops the image branch sees.

    python scripts/synthetic_samples.py DATASET_ROOT SPLIT OUT.png
"""
from __future__ import annotations

import sys

import cv2
import numpy as np

from snappose3d.data.crops import crop_person
from snappose3d.data.readers.images import load_records, read_image
from snappose3d.models.config import load_config
from snappose3d.skeleton import BONES


def main(root: str, split: str, out: str, n: int = 6) -> None:
    rec = load_records(root, split)
    crop_h, crop_w = load_config("synthetic_both").model.image_size
    picks = np.random.default_rng(0).choice(len(rec["image"]), size=n, replace=False)
    cells = []
    for i in picks:
        img = read_image(f"{root}/images/{rec['image'][i]}")
        crop, _ = crop_person(img, rec["k2d"][i], (crop_h, crop_w))
        drawn = img.copy()
        for a, b in BONES:
            pa, pb = (tuple(int(round(v)) for v in rec["k2d"][i, k]) for k in (a, b))
            cv2.line(drawn, pa, pb, (255, 255, 255), 1, cv2.LINE_AA)
        big = cv2.resize(crop, (img.shape[0] * crop_w // crop_h, img.shape[0]), interpolation=cv2.INTER_NEAREST)
        cells.append(np.concatenate([drawn, big], 1))  # the image with its 2D, then the crop the model sees
    rows = [np.concatenate(cells[k:k + 3], 1) for k in range(0, n, 3)]
    grid = np.concatenate(rows, 0)
    cv2.imwrite(out, cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
    print(f"wrote {out} ({grid.shape[1]} x {grid.shape[0]})")


if __name__ == "__main__":
    main(*sys.argv[1:4])
