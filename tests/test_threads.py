"""Threads: detectors in several threads give what they give one after another; a shared one refuses.

Each test thread opens its own detector (so opening, compiling and, for the
``graph`` variant, capturing also run concurrently) and processes its own
clip; the results must equal, exactly, those of the same clips run one
after another in the main thread.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import bbme
from bbme.exclusive import ConcurrentUseError
from bbme.synthetic import SyntheticClip

from conftest import kernel_engines

THREADS = 6
FRAMES = 10


def engines_here() -> list[tuple[str, str | None]]:
    """The reference, every kernel backend and variant, and the comparison engine usable here."""
    engines = [("numpy", None)] + kernel_engines()
    if "opencv-stereobm" in bbme.backends():
        engines.append(("opencv-stereobm", None))
    return engines


ENGINES = engines_here()


def summary(result: bbme.Result) -> tuple:
    return (result.frame_index, result.threshold, result.motion.tobytes(), result.cost.tobytes(),
            result.histogram.tobytes(), result.projection.tobytes(), tuple(result.obstacles))


def run_clip(engine, clip, start: threading.Barrier | None = None) -> list[tuple]:
    backend, variant = engine
    if start is not None:
        start.wait()
    detector = bbme.Detector(backend=backend, variant=variant, search_range=12)
    return [summary(r) for r in map(detector.process, clip) if r is not None]


@pytest.fixture(scope="module")
def clips():
    return [list(SyntheticClip(FRAMES, height=144, width=192, seed=seed, pan=seed % 5 - 2))
            for seed in range(THREADS)]


@pytest.mark.parametrize("any_engine", ENGINES, ids=[f"{b}/{v}" if v else b for b, v in ENGINES])
def test_threads_equal_one_after_another(any_engine, clips):
    engine = any_engine
    alone = [run_clip(engine, clip) for clip in clips]
    start = threading.Barrier(THREADS)
    with ThreadPoolExecutor(THREADS) as pool:
        together = list(pool.map(lambda clip: run_clip(engine, clip, start), clips))
    for number, (a, t) in enumerate(zip(alone, together)):
        assert len(t) == len(a) == FRAMES - 1
        assert t == a, f"thread {number} differs from the same clip run alone"


def test_a_shared_detector_refuses_a_second_thread():
    detector = bbme.Detector(backend="numpy")
    frame = np.zeros((48, 64), np.uint8)
    detector.process(frame)
    inside, release = threading.Event(), threading.Event()
    original = detector._stream.run

    def slow_run(frames, *, maps=True):
        inside.set()
        assert release.wait(10)
        return original(frames, maps=maps)

    detector._stream.run = slow_run
    first = ThreadPoolExecutor(1).submit(detector.process, frame)
    assert inside.wait(10)
    with pytest.raises(ConcurrentUseError, match="in use by thread .* give each thread a detector of its own"):
        detector.process(frame)
    with pytest.raises(ConcurrentUseError):
        detector.reset()
    release.set()
    assert first.result(10).frame_index == 1
    # Handing the detector over between calls is fine, and nothing was counted twice.
    detector._stream.run = original
    assert ThreadPoolExecutor(1).submit(detector.process, frame).result(10).frame_index == 2
    assert detector.frame_index == 3
