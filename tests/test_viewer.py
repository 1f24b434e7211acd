"""The HTML viewer (snappose3d.inference.outputs.viewer) on real predict outputs: the file itself,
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
from snappose3d.figures import NOT_LIFTED_MARK
from snappose3d.inference.outputs.viewer import MAX_SIDE, frame_jpeg, write_viewer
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
    return doc, write_viewer(doc, [frame_jpeg(_rgb(SAMPLE))], out / f"{SAMPLE.stem}.html")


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
        frames.append(frame_jpeg(cv2.cvtColor(got[1], cv2.COLOR_BGR2RGB)))
    cap.release()
    assert len(frames) == len(doc["frames"]) == 5
    return doc, write_viewer(doc, iter(frames), out / "clip.html")


@pytest.fixture(scope="module")
def smoothed(tmp_path_factory, video):
    """The same video through predict with --smooth: the page predict writes."""
    out = tmp_path_factory.mktemp("smoothed")
    doc = _predict(Path(video[0]["source"]), out, "-H", "8", "--smooth")
    return doc, out / "clip.html"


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


def _page_doc(path: Path) -> dict:
    return json.loads(_Page(path.read_text(encoding="utf-8")).scripts["snappose3d-doc"])


def test_smoothed_poses_and_their_switch_only_when_smoothed(video, smoothed):
    doc, path = smoothed
    data = _page_doc(path)
    assert data["smoothed"] is True and _switches(path) == ["show-hypotheses", "show-smoothed"]
    for frame, src in zip(data["frames"], doc["frames"]):
        for person, p in zip(frame["people"], src["people"]):  # mm, rounded
            assert np.allclose(np.array(person["pose_3d_smoothed"]) / 1000, p["pose_3d_smoothed"], atol=6e-4)
            assert np.allclose(np.array(person["root_smoothed"]) / 1000, p["root_camera_smoothed"], atol=6e-4)
    plain = _page_doc(video[1])
    assert plain["smoothed"] is False and _switches(video[1]) == ["show-hypotheses"]
    assert not any("pose_3d_smoothed" in p for f in plain["frames"] for p in f["people"])


def _switches(path: Path) -> list[str]:
    return [a["id"] for tag, a in _Page(path.read_text(encoding="utf-8")).attrs if tag == "input" and a.get("type") == "checkbox"]


def test_a_person_not_lifted_keeps_their_2d_and_note(photo, tmp_path):
    doc = copy.deepcopy(photo[0])
    doc["frames"][0]["people"][1].update(pose_3d=None, hypotheses=None, joint_std=None, note="not lifted: a test")
    (woman, man) = _page_doc(write_viewer(doc, [], tmp_path / "one.html"))["frames"][0]["people"]
    assert woman["pose_3d"] is not None and man["pose_3d"] is None and man["note"] == "not lifted: a test"
    assert man["keypoints_2d"] == doc["frames"][0]["people"][1]["keypoints_2d"]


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
        # Every text drawn on a canvas (the people's numbers among them), in window.drawnTexts.
        self.page.add_init_script("window.drawnTexts = []; const fill = CanvasRenderingContext2D.prototype.fillText;"
                                  "CanvasRenderingContext2D.prototype.fillText = function (t, ...a) {"
                                  " window.drawnTexts.push(String(t)); return fill.call(this, t, ...a); };")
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
    woman, man = doc["frames"][0]["people"]
    woman["track"], man["track"] = 7, 3  # numbered by track, not by place (1, 2)
    man.update(pose_3d=None, hypotheses=None, joint_std=None, confidence=None, note="not lifted: a test")
    man["keypoints_2d"][3] = [None, None]  # a joint without a position
    v = Viewer(browser, write_viewer(doc, [None], tmp_path / "blank.html"))
    assert v.errors == [] and v.requests == []
    assert v.page.evaluate("document.body.dataset.image") == "none"
    assert _changed(v.pixels("#view2d"), (230, 230, 230)) > 0.002  # the 2D of both on the blank canvas
    assert _changed(v.pixels(), BACKGROUND_3D) > 0.005  # the one lifted
    assert v.page.locator("#notes").text_content() == "3: not lifted: a test"
    labels = [t for t in v.page.evaluate("window.drawnTexts") if t in ("1", "2", "3", "7") or "only" in t]
    assert sorted(set(labels)) == ["3 " + NOT_LIFTED_MARK, "7"]  # 2D: both; 3D: the woman alone
    # The man's 2D is drawn dimmed: fainter than when he is lifted.
    lifted = Viewer(browser, write_viewer(photo[0], [None], tmp_path / "both.html"))
    x0, y0, x1, y1 = man["box"]
    region = lambda px: px[int(y0 * px.shape[0] / 960):int(y1 * px.shape[0] / 960),  # noqa: E731
                           int(x0 * px.shape[1] / 544):int(x1 * px.shape[1] / 544)]
    dimmed, full = (_contrast(region(page.pixels("#view2d"))) for page in (v, lifted))
    assert 0 < dimmed < 0.7 * full
    v.page.close()
    lifted.page.close()


def _contrast(px: np.ndarray) -> float:
    """How far the pixels are from the blank canvas's grey, on average."""
    return float(np.abs(px.astype(int) - 230).max(axis=-1).mean())


def test_smoothed_switch_changes_the_3d_only(browser, smoothed):
    v = Viewer(browser, smoothed[1])
    assert v.errors == [] and v.requests == []
    switch = v.page.locator("#show-smoothed")
    assert switch.is_visible() and switch.is_checked()  # smoothed is what --smooth asked for
    shown, shown_2d = v.pixels(), v.pixels("#view2d")
    switch.uncheck()
    lifted = v.pixels()
    assert _changed(lifted, shown) > 0.001  # the lifted poses are elsewhere
    assert _changed(v.pixels("#view2d"), shown_2d) < 1e-4  # the 2D is what the camera saw either way
    switch.check()
    assert _changed(v.pixels(), shown) < 1e-4
    assert v.errors == []
    v.page.close()


def test_photo_page_has_no_smoothed_switch(photo_page):
    assert photo_page.page.locator("#show-smoothed").count() == 0
