"""A labelled multi-person test set for the 2D front end (people found, joints hidden), built
from the real frames at hand; nothing in it is trained on and none of it is committed.

    python scripts/make_person_set.py --data ../shared/data --samples ../shared/samples \
        --reference runs/pose2sim/reference.npz --out runs/personset
    # a second set of the same kinds, for checking that a change holds beyond the set it was made on:
    python scripts/make_person_set.py ... --seed 20261217 --pose2sim-offset 2 --out runs/personset_b

Writes ``<out>/images/*.jpg`` and ``<out>/labels.json``: per image its ``subset``, size and
people, each with ``keypoints`` (17, 2) px in the Human3.6M order (positions outside the
image kept), ``in_view`` (17,) (inside the image and not covered by someone pasted over
them), ``cut`` (17,) (outside the image: what a cut-off person lacks) and ``height_px``
(the longer side of the box around all 17 joints, in view or not); and ``ignore``, boxes of
people the labels lack (the bystanders of two Pose2Sim views, boxed by hand), where a
person found is not counted as false. Subsets:

* ``pose2sim``: every 5th frame of the four Pose2Sim multi-person views (1080 x 1920, two
  people), labelled with the triangulated reference (``scripts/pose2sim_reference.py``)
  projected into each view through the corrected calibration;
* ``mosaic``: 1 to 12 people, 60 to 600 px tall, pasted (feathered edges) onto a
  people-free crop of a Pose2Sim view (the per-pixel median over the frames where no one
  stands on the pixel);
* ``edge``: mosaics whose people are partly outside the frame (30 to 70 % of their box in view);
* ``upper``: one person's real frame with its bottom cut away between the elbows and the
  knees (a portrait's framing), at portrait and landscape sizes;
* ``backlit`` and ``lowcontrast``: copies of images of the other subsets, people darkened
  against a brightened, glaring background, or the whole image's contrast cut to 30 %.

People come from the four real Human3.6M frames, the four real MPI-INF-3DHP frames (their
true 2D) and the Pose2Sim frames where the two people stand apart (the reference's 2D).
"""
from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import cv2
import numpy as np

from snappose3d.data.readers.pose2sim import load_reference, project_points
from snappose3d.inference.detection.tracking import iou
from snappose3d.skeleton import FLIP_PERM, JOINT_NAMES, convert

SEED = 20261216
POSE2SIM_STRIDE = 5  # frames of a view apart in the pose2sim subset
CROP_MARGIN = (0.25, 0.12)  # a person's crop: their joints' box widened by this (x, y) fraction of its size
HEAD_MARGIN = 0.10  # and raised by this fraction of its height above the head joint (its top)
FEATHER = 0.08  # the pasted crop fades out over this fraction of its side
HEIGHTS_PX = (60, 600)
CANVASES = ((1920, 1080), (1080, 1920), (1280, 720))
COVERED = 0.5  # a joint under a later paste whose alpha exceeds this is covered
JPEG_QUALITY = 92
BACKGROUND_STRIDE = 2  # frames apart in a view's background median
BACKGROUND_TRIES = 60
# Bystanders of the Pose2Sim views whom the reference (two people) lacks, boxed by hand (px):
# a person found there is not counted as false, and backgrounds avoid them.
BYSTANDERS = {"cam01": [[0.0, 270.0, 150.0, 780.0]], "cam02": [[735.0, 470.0, 860.0, 890.0]]}


def person(keypoints: np.ndarray, size: tuple[int, int], covered: np.ndarray | None = None) -> dict:
    """A label: (17, 2) px and the image's (w, h)."""
    k = np.asarray(keypoints, float)
    inside = (k[:, 0] >= 0) & (k[:, 0] < size[0]) & (k[:, 1] >= 0) & (k[:, 1] < size[1])
    in_view = inside if covered is None else inside & ~covered
    return {"keypoints": np.round(k, 2).tolist(), "in_view": in_view.tolist(), "cut": (~inside).tolist(),
            "height_px": float(np.max(k.max(0) - k.min(0)))}


def crop_box(k: np.ndarray) -> np.ndarray:
    lo, hi = k.min(0), k.max(0)
    span = hi - lo
    return np.array([lo[0] - CROP_MARGIN[0] * span[0] - 0.1 * span[1], lo[1] - (CROP_MARGIN[1] + HEAD_MARGIN) * span[1],
                     hi[0] + CROP_MARGIN[0] * span[0] + 0.1 * span[1], hi[1] + CROP_MARGIN[1] * span[1]])


class Sources:
    """The labelled people: (image, (17, 2) px keypoints, source name), and the backgrounds."""

    def __init__(self, data: Path, samples: Path, reference: Path):
        self.people: list[tuple[np.ndarray, np.ndarray, str]] = []
        for npz, folder, layout in ((data / "h36m/real_frames/test_h36m_body3d.npz", data / "h36m/real_frames", "h36m"),
                                    (data / "3dhp/real_frames/test_3dhp_train.npz", data / "3dhp/real_frames", "3dhp"),
                                    (data / "3dhp/real_frames/test_3dhp_test.npz", data / "3dhp/real_frames", "3dhp")):
            with np.load(npz) as z:
                for name, part in zip(z["imgname"], z["part"]):
                    image = _read(folder / Path(str(name)).name)
                    self.people.append((image, convert(part[:, :2], layout), Path(str(name)).stem))
        ref = load_reference(reference)
        self.videos = sorted((samples / "pose2sim_multiperson/videos").glob("cam*.mp4"))
        self.views: dict[str, tuple[list[np.ndarray], np.ndarray]] = {}  # name -> (frames, (F, P, 17, 2) px)
        self.backgrounds: list[tuple[np.ndarray, np.ndarray]] = []  # (image, not-clean mask) per view
        self.ignore: dict[str, list[list[float]]] = {}  # view -> boxes of the people the reference lacks
        for video in self.videos:
            frames = _frames(video)
            cam = ref["cameras"][video.stem]
            k2d = convert(project_points(cam, ref["world_3d"]), "mediapipe")  # (F, P, 17, 2)
            self.views[video.stem] = (frames, k2d)
            self.ignore[video.stem] = BYSTANDERS.get(video.stem, [])
            self.backgrounds.append(empty_room(frames, k2d, self.ignore[video.stem]))
            for f in range(0, len(frames), 10):
                crops = [crop_box(k) for k in k2d[f] if np.isfinite(k).all()]
                if len(crops) == 2 and not _overlap(*crops):  # a crop with only one person in it
                    for k in k2d[f]:
                        self.people.append((frames[f], k, f"{video.stem}_{f:03d}"))


def empty_room(frames: list[np.ndarray], k2d: np.ndarray, bystanders: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """A view's background and where it is not clean: the per-pixel median over the frames in
    which no labelled person's box covers the pixel (the two people move), and a (H, W) mask
    of the pixels that some person always covers or a bystander stands on."""
    stack = np.stack(frames[::BACKGROUND_STRIDE]).astype(np.float32)
    h, w = stack.shape[1:3]
    for n, f in enumerate(range(0, len(frames), BACKGROUND_STRIDE)):
        for k in k2d[f]:
            placed = np.isfinite(k).all(1)
            if placed.sum() < len(k) // 2:  # someone the reference barely places: the frame tells nothing
                stack[n] = np.nan
                break
            x0, y0, x1, y1 = np.clip(crop_box(k[placed]), 0, [w, h, w, h]).astype(int)
            stack[n, y0:y1, x0:x1] = np.nan
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN pixels: the mask says so
        median = np.nanmedian(stack, axis=0)
    dirty = np.isnan(median).any(-1)
    for x0, y0, x1, y1 in bystanders:
        dirty[int(y0):int(y1), int(x0):int(x1)] = True
    return np.nan_to_num(median).astype(np.uint8), dirty


def background(rng: np.random.Generator, src: "Sources", w: int, h: int) -> np.ndarray:
    """A (h, w) people-free background: of BACKGROUND_TRIES random crops of a view's
    background with the canvas's aspect (at least half the view's size), the cleanest,
    its few unclean pixels inpainted, resized to the canvas."""
    room, dirty = src.backgrounds[rng.integers(len(src.backgrounds))]
    H, W = dirty.shape
    best = None
    for _ in range(BACKGROUND_TRIES):
        cw = rng.uniform(0.5, 1.0) * min(W, H * w / h)
        ch = cw * h / w
        x0, y0 = rng.uniform(0, W - cw), rng.uniform(0, H - ch)
        box = (int(x0), int(y0), int(x0 + cw), int(y0 + ch))
        bad = dirty[box[1]:box[3], box[0]:box[2]].mean()
        if best is None or bad < best[0]:
            best = (bad, box)
    x0, y0, x1, y1 = best[1]
    crop = cv2.inpaint(room[y0:y1, x0:x1], dirty[y0:y1, x0:x1].astype(np.uint8), 5, cv2.INPAINT_TELEA)
    crop = cv2.resize(crop, (w, h), interpolation=cv2.INTER_CUBIC)
    return crop[:, ::-1].copy() if rng.random() < 0.5 else crop


def _read(path: Path) -> np.ndarray:
    image = cv2.imread(str(path))
    if image is None:
        raise FileNotFoundError(f"cannot read {path}")
    return image


def _frames(video: Path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(video))
    frames = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        frames.append(bgr)
    cap.release()
    return frames


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(min(a[2], b[2]) > max(a[0], b[0]) and min(a[3], b[3]) > max(a[1], b[1]))


def _feathered(h: int, w: int) -> np.ndarray:
    """(h, w) alpha: 1 inside, falling linearly to 0 over FEATHER of each side at the edges."""
    ramp = lambda n: np.clip(np.minimum(np.arange(n) + 0.5, n - np.arange(n) - 0.5) / max(FEATHER * n, 1.0), 0, 1)  # noqa: E731
    return np.minimum(ramp(h)[:, None], ramp(w)[None, :])


def paste(canvas: np.ndarray, image: np.ndarray, k: np.ndarray, height: float,
          at: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Paste the person with keypoints ``k`` of ``image`` into ``canvas`` (in place) so that their
    joints' box is ``height`` px tall with its top-left corner at ``at``; returns their keypoints
    there and the (H, W) alpha pasted (what covers the people pasted before)."""
    box = crop_box(k)
    scale = height / max(np.ptp(k[:, 1]), 1.0)
    src = np.array([[box[0], box[1]], [box[2], box[1]], [box[0], box[3]]], np.float32)
    origin = np.array(at) - (k.min(0) - box[:2]) * scale
    w, h = int(np.ceil((box[2] - box[0]) * scale)), int(np.ceil((box[3] - box[1]) * scale))
    dst = np.float32([origin, origin + [w, 0], origin + [0, h]])
    m = cv2.getAffineTransform(src, dst)
    H, W = canvas.shape[:2]
    warped = cv2.warpAffine(image, m, (W, H), flags=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)
    alpha = np.zeros((H, W), np.float32)
    x0, y0 = int(round(origin[0])), int(round(origin[1]))
    a = _feathered(h, w)
    ys, xs = slice(max(y0, 0), min(y0 + h, H)), slice(max(x0, 0), min(x0 + w, W))
    alpha[ys, xs] = a[ys.start - y0:ys.stop - y0, xs.start - x0:xs.stop - x0]
    canvas[:] = (canvas * (1 - alpha[..., None]) + warped * alpha[..., None]).astype(np.uint8)
    return k * scale + (np.array(at) - k.min(0) * scale), alpha


def mosaic(rng: np.random.Generator, src: Sources, count: int, edge: bool) -> tuple[np.ndarray, list[dict]]:
    w, h = CANVASES[rng.integers(len(CANVASES))]
    canvas = background(rng, src, w, h)
    placed: list[tuple[np.ndarray, np.ndarray]] = []  # (keypoints, alpha pasted)
    boxes: list[np.ndarray] = []
    for _ in range(count):
        image, k, _ = src.people[rng.integers(len(src.people))]
        if rng.random() < 0.5:  # a mirrored person: the image and its keypoints, sides swapped
            image, k = image[:, ::-1], _mirror(k, image.shape[1])
        height = float(np.exp(rng.uniform(*np.log(HEIGHTS_PX))))
        height = min(height, 0.95 * h)
        width = height * np.ptp(k[:, 0]) / max(np.ptp(k[:, 1]), 1.0)
        for _try in range(30):  # somewhere not over someone else's head
            if edge:
                side = rng.integers(4)
                frac = rng.uniform(0.3, 0.7)  # of the box in view
                x = rng.uniform(0, max(w - width, 1))
                y = rng.uniform(0, max(h - height, 1))
                x = (-(1 - frac) * width if side == 0 else w - frac * width) if side < 2 else x
                y = (-(1 - frac) * height if side == 2 else h - frac * height) if side >= 2 else y
            else:
                x, y = rng.uniform(0, max(w - width, 1)), rng.uniform(0, max(h - height, 1))
            box = np.array([x, y, x + width, y + height])
            if all(iou(box, b) < 0.2 for b in boxes):
                break
        else:
            continue
        boxes.append(box)
        placed.append(paste(canvas, np.ascontiguousarray(image), k, height, (x, y)))
    labels = []
    for n, (kp, _) in enumerate(placed):
        covered = np.zeros(17, bool)
        for _, alpha in placed[n + 1:]:  # pasted later, over them
            covered |= _sample(alpha, kp) > COVERED
        labels.append(person(kp, (w, h), covered))
    return canvas, labels


def _sample(alpha: np.ndarray, k: np.ndarray) -> np.ndarray:
    h, w = alpha.shape
    x = np.clip(np.round(k[:, 0]).astype(int), 0, w - 1)
    y = np.clip(np.round(k[:, 1]).astype(int), 0, h - 1)
    return alpha[y, x]


def _mirror(k: np.ndarray, width: int) -> np.ndarray:
    m = k[list(FLIP_PERM)].copy()
    m[:, 0] = width - 1 - m[:, 0]
    return m


def upper_body(rng: np.random.Generator, src: Sources) -> tuple[np.ndarray, list[dict]]:
    """One person's frame cut below, between the elbows' and the knees' height, and framed
    around them as a portrait or a landscape shot."""
    image, k, _ = src.people[rng.integers(len(src.people))]
    j = {n: JOINT_NAMES.index(n) for n in ("l_elbow", "r_elbow", "l_knee", "r_knee", "head")}
    elbow = max(k[j["l_elbow"], 1], k[j["r_elbow"], 1])
    knee = min(k[j["l_knee"], 1], k[j["r_knee"], 1])
    bottom = rng.uniform(elbow, max(knee, elbow + 1))
    top = k[j["head"], 1] - rng.uniform(0.1, 0.6) * (bottom - k[j["head"], 1])
    aspect = (3 / 4, 16 / 9)[rng.integers(2)]  # w / h
    hh = bottom - top
    ww = hh * aspect
    cx = k[:, 0].mean() + rng.uniform(-0.15, 0.15) * ww
    x0, y0 = cx - ww / 2, top
    out_h = int(rng.choice([720, 960, 1280]))
    out_w = int(round(out_h * aspect))
    s = out_h / hh
    m = np.float32([[s, 0, -x0 * s], [0, s, -y0 * s]])
    frame = cv2.warpAffine(image, m, (out_w, out_h), flags=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REFLECT)
    return frame, [person((k - [x0, y0]) * s, (out_w, out_h))]


def backlit(rng: np.random.Generator, image: np.ndarray, labels: list[dict]) -> np.ndarray:
    """People dark against a bright background with a glare: a soft mask around each person."""
    h, w = image.shape[:2]
    mask = np.zeros((h, w), np.float32)
    for p in labels:
        k = np.asarray(p["keypoints"])
        b = crop_box(k)
        cv2.rectangle(mask, (int(b[0]), int(b[1])), (int(b[2]), int(b[3])), 1.0, -1)
    mask = cv2.GaussianBlur(mask, (0, 0), max(h, w) / 100)[..., None]
    img = image.astype(np.float32) / 255
    dark = rng.uniform(0.2, 0.4) * img ** 1.3
    yy, xx = np.mgrid[0:h, 0:w]
    gx, gy = rng.uniform(0, w), rng.uniform(0, h * 0.4)
    glare = np.exp(-((xx - gx) ** 2 + (yy - gy) ** 2) / (2 * (0.4 * max(h, w)) ** 2))[..., None]
    bright = np.clip(0.45 + 0.55 * img + 0.5 * glare, 0, 1)
    return (np.clip(mask * dark + (1 - mask) * bright, 0, 1) * 255).astype(np.uint8)


def low_contrast(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    img = image.astype(np.float32)
    grey = rng.uniform(100, 170)
    return np.clip(grey + (img - img.mean()) * 0.3, 0, 255).astype(np.uint8)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="shared/data")
    ap.add_argument("--samples", type=Path, required=True, help="shared/samples")
    ap.add_argument("--reference", type=Path, required=True, help="the npz of scripts/pose2sim_reference.py")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--count", type=int, default=40, help="images per generated subset")
    ap.add_argument("--seed", type=int, default=SEED, help="another seed makes another set of the same kinds")
    ap.add_argument("--pose2sim-offset", type=int, default=0,
                    help=f"the first Pose2Sim frame taken (then every {POSE2SIM_STRIDE}th); "
                         f"0 to {POSE2SIM_STRIDE - 1}, another offset takes other frames")
    args = ap.parse_args()
    if not 0 <= args.pose2sim_offset < POSE2SIM_STRIDE:
        ap.error(f"--pose2sim-offset must be 0 to {POSE2SIM_STRIDE - 1}, got {args.pose2sim_offset}")
    rng = np.random.default_rng(args.seed)
    src = Sources(args.data, args.samples, args.reference)
    (args.out / "images").mkdir(parents=True, exist_ok=True)
    records = []

    def add(name: str, subset: str, image: np.ndarray, labels: list[dict], ignore: list | None = None) -> None:
        cv2.imwrite(str(args.out / "images" / f"{name}.jpg"), image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        records.append({"file": f"images/{name}.jpg", "subset": subset, "width": image.shape[1],
                        "height": image.shape[0], "people": labels, "ignore": ignore or []})

    for view, (frames, k2d) in src.views.items():
        for f in range(args.pose2sim_offset, len(frames), POSE2SIM_STRIDE):
            size = (frames[f].shape[1], frames[f].shape[0])
            add(f"pose2sim_{view}_{f:03d}", "pose2sim", frames[f],
                [person(k, size) for k in k2d[f] if np.isfinite(k).all()], src.ignore[view])
    for i in range(2 * args.count):
        count = int(rng.choice([1, 2, 3, 4, 5, 6, 8, 10, 12]))
        add(f"mosaic_{i:03d}", "mosaic", *mosaic(rng, src, count, edge=False))
    for i in range(args.count):
        add(f"edge_{i:03d}", "edge", *mosaic(rng, src, int(rng.integers(1, 5)), edge=True))
    for i in range(args.count):
        add(f"upper_{i:03d}", "upper", *upper_body(rng, src))
    originals = list(records)
    changes = (("backlit", lambda im, lab: backlit(rng, im, lab)), ("lowcontrast", lambda im, lab: low_contrast(rng, im)))
    for kind, change in changes:
        for i in rng.choice(len(originals), size=args.count, replace=False):
            r = originals[i]
            image = cv2.imread(str(args.out / r["file"]))
            add(f"{kind}_{Path(r['file']).stem}", kind, change(image, r["people"]), r["people"], r["ignore"])
    doc = {"format": "snappose3d.personset/1", "joint_names": list(JOINT_NAMES), "seed": args.seed,
           "pose2sim_offset": args.pose2sim_offset,
           "units": {"keypoints": "px, Human3.6M order", "height_px": "px, longer side of the box around all 17 joints"},
           "images": records}
    (args.out / "labels.json").write_text(json.dumps(doc))
    counts = {s: sum(r["subset"] == s for r in records) for s in dict.fromkeys(r["subset"] for r in records)}
    people = sum(len(r["people"]) for r in records)
    print(f"wrote {len(records)} images ({counts}), {people} people, to {args.out}")


if __name__ == "__main__":
    main()
