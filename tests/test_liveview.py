"""The live view: its address rules, the server on the loopback, and a real headless Chromium
loading the page during a ``bbme detect --serve`` run on a clip."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

import bbme
from bbme.liveview import parse_address, start_live_view
from bbme.render import panel_shape
from bbme.records import frame_record
from bbme.synthetic import SyntheticClip
from bbme.video import VideoFileWriter

from conftest import skip_unless_required
from devtools import Browser, find_chromium


# -- addresses -----------------------------------------------------------------


@pytest.mark.parametrize("text, want", [("127.0.0.1:8080", ("127.0.0.1", 8080)), (":9000", ("127.0.0.1", 9000)),
                                        ("8081", ("127.0.0.1", 8081)), ("localhost:0", ("localhost", 0)),
                                        ("[::1]:8080", ("::1", 8080)), ("127.5.0.1:80", ("127.5.0.1", 80))])
def test_loopback_addresses(text, want):
    assert parse_address(text) == want


@pytest.mark.parametrize("text", ["0.0.0.0:8080", "192.168.1.5:8080", "robot.local:8080", "[::]:8080"])
def test_other_addresses_need_consent(text):
    with pytest.raises(ValueError, match="not the loopback.*--serve-any"):
        parse_address(text)
    assert parse_address(text, allow_any=True)[1] == 8080


@pytest.mark.parametrize("text", ["127.0.0.1:http", "127.0.0.1:70000", "127.0.0.1:"])
def test_bad_ports(text):
    with pytest.raises(ValueError, match="port 0..65535"):
        parse_address(text)


def test_the_command_refuses_an_open_address_before_any_work(tmp_path):
    run = subprocess.run([sys.executable, "-m", "bbme", "detect", tmp_path / "missing.mp4", "--serve", "0.0.0.0:0"],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and "--serve-any" in run.stderr


# -- the server ------------------------------------------------------------------


@pytest.fixture(scope="module")
def findings():
    """(frame, result, steering, record) for a few frames of a generated clip."""
    det = bbme.Detector(backend="numpy")
    out = []
    for frame in SyntheticClip(6, height=120, width=160, seed=2):
        result = det.process(frame)
        if result is not None:
            steering = result.steering  # what the outputs carry: the decision after hysteresis
            out.append((frame, result, steering, frame_record(result)))
    return out, det.params


def get(url, timeout=10):
    with urllib.request.urlopen(url, timeout=timeout) as reply:
        return reply.headers, reply.read()


def test_page_state_and_stream(findings):
    items, params = findings
    with start_live_view("127.0.0.1:0", params=params) as live:
        headers, page = get(live.url)
        assert b"EventSource" in page and headers["Content-Type"].startswith("text/html")
        assert json.loads(get(live.url + "state.json")[1]) == {"version": 0, "fps": 0.0, "done": False}
        for item in items:
            live.publish(*item)
        state = json.loads(get(live.url + "state.json")[1])
        assert state["frame"] == items[-1][3]["frame"] and state["decision"] == items[-1][3]["decision"]
        assert state["version"] == len(items) and state["fps"] > 0
        for view, shape in (("annotated", (120, 160, 3)), ("panels", panel_shape((120, 160)))):
            reply = urllib.request.urlopen(live.url + f"stream.mjpg?view={view}", timeout=10)
            assert reply.headers["Content-Type"].startswith("multipart/x-mixed-replace")
            part = b""
            while part.count(b"\r\n\r\n") < 1 or b"\xff\xd9" not in part:
                part += reply.read1(65536)
            jpeg = part[part.index(b"\r\n\r\n") + 4: part.index(b"\xff\xd9") + 2]
            assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR).shape == shape
            reply.close()
        with pytest.raises(urllib.error.HTTPError, match="404"):
            get(live.url + "nonesuch")


def test_a_stalled_browser_never_holds_the_detector_up(findings):
    """A client that opens the stream and never reads: publishing stays a reference swap."""
    items, params = findings
    big = [(np.random.default_rng(i).integers(0, 256, (120, 160, 3), dtype=np.uint8),) + item[1:]
           for i, item in enumerate(items)]
    with start_live_view("127.0.0.1:0", params=params) as live:
        stalled = urllib.request.urlopen(live.url + "stream.mjpg", timeout=10)  # never read
        start = time.perf_counter()
        for n in range(2000):
            live.publish(*big[n % len(big)])
        elapsed = time.perf_counter() - start
        assert elapsed < 2.0, f"2000 publications took {elapsed:.2f} s"
        assert json.loads(get(live.url + "state.json")[1])["version"] == 2000
        stalled.close()


def test_events_end_when_the_run_ends(findings):
    items, params = findings
    live = start_live_view("127.0.0.1:0", params=params)
    events = urllib.request.urlopen(live.url + "events", timeout=10)
    live.publish(*items[0])
    lines = []
    closer = threading.Timer(0.3, live.close)
    closer.start()
    for raw in events:
        lines.append(raw.decode().rstrip("\n"))
        if lines[-1] == "event: end":
            break
    closer.join()
    data = [json.loads(line[len("data: "):]) for line in lines if line.startswith("data: {\"")]
    assert data and data[0]["frame"] == items[0][3]["frame"]
    assert "event: end" in lines


def test_a_port_in_use_is_one_clear_line(tmp_path, findings):
    clip = tmp_path / "clip.avi"
    with VideoFileWriter(clip, 10) as writer:
        for frame in SyntheticClip(3, height=64, width=64, seed=1):
            writer.write(frame)
    with start_live_view("127.0.0.1:0", params=findings[1]) as live:
        port = live.url.rsplit(":", 1)[1].strip("/")
        run = subprocess.run([sys.executable, "-m", "bbme", "detect", clip, "--backend", "numpy",
                              "--serve", f"127.0.0.1:{port}"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 1
    assert run.stderr.count("\n") == 1 and f"cannot serve the live view at 127.0.0.1:{port}" in run.stderr


# -- a real browser --------------------------------------------------------------

PROBE = """(() => {
  const img = document.getElementById("view");
  if (!img) return null;  // the page is still loading
  let sum = 0;
  if (img.complete && img.naturalWidth > 0) {
    const c = document.createElement("canvas");
    c.width = 32; c.height = 24;
    const g = c.getContext("2d");
    g.drawImage(img, 0, 0, 32, 24);
    for (const v of g.getImageData(0, 0, 32, 24).data) sum += v;
  }
  return {frame: document.getElementById("frame").textContent,
          decision: document.getElementById("decision").textContent,
          status: document.getElementById("status").textContent,
          width: img.naturalWidth, height: img.naturalHeight, sum: sum};
})()"""


@pytest.fixture(scope="module")
def chromium():
    path = find_chromium()
    if path is None:
        skip_unless_required("chromium", "no Chromium here (Debian: apt-get install chromium; .ci/run installs it)")
    try:
        import websocket  # noqa: F401
    except ImportError:
        skip_unless_required("chromium", "websocket-client is not installed (pip install -e '.[test]')")
    return path


def test_browser_shows_the_stream_and_the_changing_decision(tmp_path, chromium):
    clip = tmp_path / "walk.avi"
    # 96 frames at 12 fps: a run of 8 s with --realtime, time for the page to load, show frames, switch to the
    # panels and show those, also on a slow, busy machine; the decision changes at 1.6, 3.5 and 5.7 s, so a
    # page that loads late still sees one change.
    with VideoFileWriter(clip, 12) as writer:
        for frame in SyntheticClip(96, height=240, width=320, seed=7):
            writer.write(frame)
    js = tmp_path / "frames.jsonl"
    # Scale 2: the decision then changes as said above (at full size, first at frame 7: often before the
    # page has loaded).
    run = subprocess.Popen([sys.executable, "-m", "bbme", "detect", str(clip), "--backend", "numpy", "--realtime",
                            "--scale", "2", "--serve", "127.0.0.1:0", "-j", str(js), "-q"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    browser = None
    try:
        line = run.stderr.readline()
        url = re.search(r"live view at (http://\S+)", line).group(1)
        browser = Browser(chromium, tmp_path / "profile")
        browser.navigate(url)
        seen, screenshot, toggled = [], None, None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            state = browser.evaluate(PROBE)
            if state is None:
                time.sleep(0.05)
                continue
            if state["status"] == "run ended":
                break
            if state["frame"] != "-":
                seen.append(state)
                if screenshot is None and len(seen) >= 5 and state["width"]:
                    screenshot = browser.screenshot(tmp_path / "liveview.png")
                if toggled is None and len(seen) >= 8:
                    browser.evaluate('document.getElementById("toggle").click()')
                    toggled = len(seen)
            time.sleep(0.1)
        stderr = run.communicate(timeout=60)[1]
    finally:
        if browser is not None:
            browser.close()
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 0, stderr
    records = {r["frame"]: r for r in map(json.loads, js.read_text().splitlines())}
    assert len(records) == 95
    # The decision shown is the one the run decided for the frame shown, and it changes.
    for state in seen:
        assert state["decision"] == records[int(state["frame"])]["decision"], state
    assert len({s["decision"] for s in seen}) >= 2, seen
    assert len({s["frame"] for s in seen}) >= 5
    # The stream shows frames: decoded at the clip's size, their content changing; then the panels.
    before = [s for s in seen[:toggled] if s["width"]]
    assert before and all((s["width"], s["height"]) == (320, 240) for s in before)
    assert len({s["sum"] for s in before}) >= 3
    after = [s for s in seen[toggled + 5:] if s["width"]]
    assert after and (after[-1]["height"], after[-1]["width"], 3) == panel_shape((240, 320))
    assert screenshot is not None and screenshot.stat().st_size > 10_000
