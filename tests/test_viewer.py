"""The HTML viewer (snappose3d.inference.viewer) on real predict outputs: the file itself,
and the page in a real browser (Debian's chromium driven by Playwright; skipped without them)."""
import base64
import copy
import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from snappose3d.cli import main
from snappose3d.inference.viewer import MAX_SIDE, write_viewer
from snappose3d.skeleton import BONES, JOINT_NAMES, LEFT, RIGHT

SAMPLE = Path(__file__).resolve().parents[1] / "snappose3d" / "assets" / "pose2sim_cam03_frame0.jpg"
BACKGROUND_3D = (250, 250, 250)  # #fafafa, the 3D canvas before anything is drawn
CHANGED = 16  # a pixel differs when a channel moves by more than this (JPEG and antialiasing noise stays below)


def _rgb(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


def _predict(source: Path, out: Path, *extra: str) -> dict:
    res = CliRunner().invoke(main, ["predict", str(source), "--out", str(out), "--no-pictures", *extra])
    assert res.exit_code == 0, res.output
    return json.loads((out / f"{source.stem}.json").read_text())


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    """The bundled photo (two people) through predict, and its viewer."""
    out = tmp_path_factory.mktemp("photo")
    doc = _predict(SAMPLE, out)
    return doc, write_viewer(doc, [_rgb(SAMPLE)], out / f"{SAMPLE.stem}.html")


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    """A 5-frame video of the photo, shifted and mirrored (so the poses differ), through predict."""
    out = tmp_path_factory.mktemp("video")
    frame = cv2.imread(str(SAMPLE))
    h, w = frame.shape[:2]
    path = out / "clip.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (w, h))
    for f in (frame, np.roll(frame, 6, axis=1), np.roll(frame, 12, axis=1), frame[:, ::-1], np.roll(frame[:, ::-1], 6, 1)):
        writer.write(np.ascontiguousarray(f))
    writer.release()
    doc = _predict(path, out, "-H", "8")
    cap, frames = cv2.VideoCapture(str(path)), []
    while (got := cap.read())[0]:
        frames.append(cv2.cvtColor(got[1], cv2.COLOR_BGR2RGB))
    cap.release()
    assert len(frames) == len(doc["frames"]) == 5
    return doc, write_viewer(doc, iter(frames), out / "clip.html")


class _Page(HTMLParser):
    """Every tag's attributes, and the text of each script by id (None: inline code)."""

    def __init__(self, text: str):
        super().__init__()
        self.attrs: list[tuple[str, dict]] = []
        self.scripts: dict[str | None, str] = {}
        self._script: str | None = None
        self._in_script = False
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.attrs.append((tag, dict(attrs)))
        if tag == "script":
            self._in_script, self._script = True, dict(attrs).get("id")
            self.scripts[self._script] = ""

    def handle_endtag(self, tag):
        if tag == "script":
            self._in_script = False

    def handle_data(self, data):
        if self._in_script:
            self.scripts[self._script] += data


@pytest.mark.parametrize("which", ["photo", "video"])
def test_page_is_one_self_contained_file(which, request):
    doc, path = request.getfixturevalue(which)
    text = path.read_text(encoding="utf-8")
    page = _Page(text)
    frames = sorted(k for k in page.scripts if k and k.startswith("frame-"))
    assert frames == [f"frame-{i}" for i in range(len(doc["frames"]))]  # one image per frame
    assert text.count("data:image/jpeg;base64,") == len(doc["frames"])
    w, h = doc["frames"][0]["image_size"]
    for k in frames:  # JPEGs cut to MAX_SIDE on their longer side, the aspect kept
        jpeg = base64.b64decode(page.scripts[k].strip().removeprefix("data:image/jpeg;base64,"))
        im = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert max(im.shape[:2]) == MAX_SIDE and abs(im.shape[1] / im.shape[0] - w / h) < 0.01
    data = json.loads(page.scripts["snappose3d-doc"])
    assert data["skeleton"]["joint_names"] == list(JOINT_NAMES)  # written from the constants
    assert data["skeleton"]["bones"] == [list(b) for b in BONES]
    assert (data["skeleton"]["left"], data["skeleton"]["right"]) == (list(LEFT), list(RIGHT))
    person, src = data["frames"][0]["people"][0], doc["frames"][0]["people"][0]
    assert np.allclose(np.array(person["pose_3d"]) / 1000, src["pose_3d"], atol=6e-4)  # mm, rounded
    assert len(person["hypotheses"]) == len(src["hypotheses"])
    # Nothing to load from anywhere: no URL at all, every src/href a data URI, no fetching code.
    assert not re.search(r"https?://|//[a-z0-9.-]+\.[a-z]{2,}/", text, re.I)
    links = [v for _, a in page.attrs for k, v in a.items() if k in ("src", "href", "srcset", "action")]
    assert all(v.startswith("data:") for v in links), links
    code = page.scripts[None]
    assert not re.search(r"\bfetch\(|XMLHttpRequest|import\(|WebSocket|EventSource|\.src\s*=\s*['\"`]", code)


def test_frames_may_be_missing_and_the_file_lands_whole(photo, tmp_path):
    doc, _ = photo
    path = write_viewer(doc, [], tmp_path / "blank.html")  # fewer frames than the document: drawn blank
    assert "data:image/jpeg" not in path.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["blank.html"]  # no temporary left behind
    with pytest.raises(ValueError, match="joint_names"):
        write_viewer(dict(doc, joint_names=list(reversed(JOINT_NAMES))), [], tmp_path / "bad.html")
    assert not (tmp_path / "bad.html").exists()


# ---- in a browser

@pytest.fixture(scope="module")
def browser():
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("no chromium on PATH (Debian: apt-get install -y chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright; "
                                                                 "it drives the system chromium, no browser download)")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe)
        yield b
        b.close()


class Viewer:
    """A page of the viewer, with every console error, page error and request that left the file."""

    def __init__(self, browser, path: Path):
        self.page = browser.new_page(viewport={"width": 1280, "height": 760})
        self.errors: list[str] = []
        self.requests: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("requestfailed", lambda r: self.requests.append(f"failed: {r.url}"))
        self.page.on("request", lambda r: None if r.url in (path.as_uri(),) or r.url.startswith("data:")
                     else self.requests.append(r.url))
        self.page.goto(path.as_uri())
        self.page.wait_for_function("document.body.dataset.image !== 'loading'")

    def pixels(self, selector: str = "#view3d") -> np.ndarray:
        png = self.page.locator(selector).screenshot()
        return cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)

    def drag(self, dx: float, dy: float) -> None:
        box = self.page.locator("#view3d").bounding_box()
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        self.page.mouse.move(x, y)
        self.page.mouse.down()
        self.page.mouse.move(x + dx, y + dy, steps=5)
        self.page.mouse.up()


def _changed(a: np.ndarray, b) -> float:
    """The fraction of pixels of ``a`` that differ from ``b`` (an image or a colour)."""
    return float(np.mean(np.abs(a.astype(int) - np.asarray(b, dtype=int)).max(axis=-1) > CHANGED))


@pytest.fixture
def photo_page(browser, photo):
    v = Viewer(browser, photo[1])
    yield v
    v.page.close()


def test_photo_opens_cleanly_and_draws_both_views(photo_page):
    v = photo_page
    assert v.errors == [] and v.requests == []
    assert v.page.evaluate("document.body.dataset.image") == "drawn"
    assert _changed(v.pixels(), BACKGROUND_3D) > 0.01  # grid, two skeletons and their clouds
    assert _changed(v.pixels("#view2d"), (230, 230, 230)) > 0.5  # the photo, not the blank canvas
    assert v.page.locator("#player").is_hidden()  # one image: no slider


def test_drag_rotates_and_wheel_zooms(photo_page):
    v = photo_page
    before = v.pixels()
    v.drag(120, 40)
    rotated = v.pixels()
    assert _changed(rotated, before) > 0.005
    v.page.mouse.wheel(0, -400)  # the pointer is still over the 3D canvas
    v.page.wait_for_timeout(50)
    assert _changed(v.pixels(), rotated) > 0.005
    v.page.locator("#view3d").dblclick()  # back to the first view
    assert _changed(v.pixels(), before) < 1e-4
    assert v.errors == []


def test_hypotheses_checkbox_switches_the_clouds(photo_page):
    v = photo_page
    with_clouds = v.pixels()
    v.page.locator("#show-hypotheses").uncheck()
    without = v.pixels()
    assert _changed(without, with_clouds) > 0.001
    assert _changed(without, BACKGROUND_3D) > 0.005  # the skeletons stay
    v.page.locator("#show-hypotheses").check()
    assert _changed(v.pixels(), with_clouds) < 1e-4  # the same picture again


def test_video_slider_and_play_change_the_frame(browser, video):
    doc, path = video
    v = Viewer(browser, path)
    assert v.errors == [] and v.requests == []
    assert v.page.locator("#player").is_visible()
    index = v.page.locator("#frame-index")
    assert index.text_content() == "0"
    first, first_2d = v.pixels(), v.pixels("#view2d")
    v.page.locator("#slider").focus()
    v.page.keyboard.press("End")  # the last frame: mirrored, so another pose
    v.page.wait_for_function("document.body.dataset.image === 'drawn'")
    assert index.text_content() == str(doc["frames"][-1]["index"]) == "4"
    assert _changed(v.pixels(), first) > 0.005
    assert _changed(v.pixels("#view2d"), first_2d) > 0.05
    v.page.keyboard.press("Home")
    v.page.wait_for_function("document.body.dataset.image === 'drawn'")
    assert index.text_content() == "0" and _changed(v.pixels(), first) < 1e-4  # the first picture again
    v.page.locator("#play").click()  # 10 fps: a frame every 100 ms
    v.page.wait_for_function("document.getElementById('frame-index').textContent !== '0'", timeout=3000)
    v.page.locator("#play").click()
    stopped = index.text_content()
    v.page.wait_for_timeout(300)
    assert index.text_content() == stopped
    assert v.errors == []
    v.page.close()


def test_no_image_and_a_person_not_lifted(browser, photo, tmp_path):
    doc = copy.deepcopy(photo[0])
    man = doc["frames"][0]["people"][1]
    man.update(pose_3d=None, hypotheses=None, joint_std=None, confidence=None, note="not lifted: a test")
    man["keypoints_2d"][3] = [None, None]  # a joint without a position
    v = Viewer(browser, write_viewer(doc, [None], tmp_path / "blank.html"))
    assert v.errors == [] and v.requests == []
    assert v.page.evaluate("document.body.dataset.image") == "none"
    assert _changed(v.pixels("#view2d"), (230, 230, 230)) > 0.002  # the 2D of both on the blank canvas
    assert _changed(v.pixels(), BACKGROUND_3D) > 0.005  # the one lifted
    assert "not lifted: a test" in v.page.locator("#notes").text_content()
    v.page.close()
