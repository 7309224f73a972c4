"""``bbme detect --decode nvdec``: the NV12 conversion, the source's plumbing, and every error line.

Here (no GPU, no PyNvVideoCodec): the NV12-to-BGR kernel runs on Warp's CPU
device against OpenCV's ``COLOR_YUV2BGR_NV12`` (bit for bit), the source
runs over a stand-in decoder handing out NV12 frames on the CPU, and the
command line's refusals are checked. Where PyNvVideoCodec and a Warp CUDA
backend exist, a real clip is decoded on the GPU.
"""

from __future__ import annotations

import sys
import types

import cv2
import numpy as np
import pytest

import bbme
from bbme.cli import main
from bbme.sources import InputError
from bbme.synthetic import SyntheticClip

from conftest import skip_without_data
from test_conformance import assert_same_result


def warp_cpu():
    import warp as wp

    return wp.get_device("cpu")


def bgr_to_nv12(frame: np.ndarray) -> np.ndarray:
    """An NV12 frame (H * 3 / 2, W) of a BGR frame, through OpenCV's I420 and interleaving U, V."""
    height, width = frame.shape[:2]
    i420 = cv2.cvtColor(frame, cv2.COLOR_BGR2YUV_I420)
    y, u, v = i420[:height], i420[height:height + height // 4], i420[height + height // 4:]
    uv = np.empty((height // 2, width), np.uint8)
    uv[:, 0::2] = u.reshape(height // 2, width // 2)
    uv[:, 1::2] = v.reshape(height // 2, width // 2)
    return np.vstack([y, uv])


@pytest.mark.parametrize("height, width, pitch", [(48, 64, 64), (30, 50, 50), (2, 2, 2), (96, 160, 192)])
def test_nv12_conversion_equals_opencv(height, width, pitch):
    import warp as wp

    from bbme.kernels import warp_nv12

    rng = np.random.default_rng(height * width)
    padded = rng.integers(0, 256, (height * 3 // 2, pitch), dtype=np.uint8)
    nv12 = padded[:, :width]  # rows of a pitched surface, as a decoder hands them out
    source = wp.array(ptr=nv12.ctypes.data, dtype=wp.uint8, shape=nv12.shape, strides=nv12.strides, device="cpu")
    out = wp.zeros((height, width, 3), dtype=wp.uint8, device="cpu")
    wp.launch(warp_nv12.nv12_to_bgr, dim=(height, width), inputs=[source, out], device="cpu")
    expected = cv2.cvtColor(np.ascontiguousarray(nv12), cv2.COLOR_YUV2BGR_NV12)
    assert np.array_equal(out.numpy(), expected)


class StandInCodec:
    """What bbme uses of PyNvVideoCodec, over NV12 frames in host memory (NumPy arrays speak DLPack)."""

    class OutputColorType:
        NATIVE = "native"

    def __init__(self, frames, fps=25.0, fail_after=None):
        self.frames, self.fps, self.fail_after, self.opened = frames, fps, fail_after, []

    def SimpleDecoder(self, path, **options):  # noqa: N802 - the library's name
        self.opened.append((path, options))
        codec = self

        class Decoder:
            given = 0

            def get_stream_metadata(self):
                return types.SimpleNamespace(average_fps=codec.fps, width=codec.frames[0].shape[1])

            def __len__(self):
                return len(codec.frames)

            def get_batch_frames(self, count):
                if codec.fail_after is not None and self.given >= codec.fail_after:
                    raise RuntimeError("CUDA_ERROR_LAUNCH_FAILED")
                batch = codec.frames[self.given:self.given + count]
                self.given += len(batch)
                return batch

        return Decoder()


@pytest.fixture(scope="module")
def clip():
    return list(SyntheticClip(11, height=48, width=64, seed=3, pan=2))


def test_source_decodes_every_frame_into_detector_input(tmp_path, clip):
    from bbme.sources.nvdec import NvdecSource

    path = tmp_path / "clip.mp4"
    path.write_bytes(b"stand-in")
    codec = StandInCodec([bgr_to_nv12(f) for f in clip])
    source = NvdecSource(path, device=warp_cpu(), codec=codec)
    assert source.fps == 25.0 and source.frame_count == len(clip)
    assert codec.opened[0][1]["use_device_memory"] and codec.opened[0][1]["output_color_type"] == "native"
    decoded = [f.numpy().copy() for f in source]  # copied: the source reuses a ring of a few arrays
    assert source.frames_read == len(clip)
    expected = [cv2.cvtColor(bgr_to_nv12(f), cv2.COLOR_YUV2BGR_NV12) for f in clip]
    assert all(np.array_equal(d, e) for d, e in zip(decoded, expected))
    # The arrays it yields go to the detector as they are (Warp arrays speak DLPack).
    reference = bbme.Detector(backend="numpy", block_size=8, search_range=6, scale=1)
    detector = bbme.Detector(backend="warp:cpu", block_size=8, search_range=6, scale=1)
    source = NvdecSource(path, device=warp_cpu(), codec=StandInCodec(codec.frames))
    for frame, host in zip(source, expected):
        want, got = reference.process(host), detector.process(frame)
        if want is not None:
            assert_same_result(want, got)


def test_source_errors(tmp_path, clip):
    from bbme.sources.nvdec import NvdecSource

    with pytest.raises(InputError, match="no such file"):
        NvdecSource(tmp_path / "absent.mp4", device=warp_cpu(), codec=StandInCodec([]))
    path = tmp_path / "clip.mp4"
    path.write_bytes(b"stand-in")
    source = NvdecSource(path, device=warp_cpu(), codec=StandInCodec([bgr_to_nv12(f) for f in clip], fail_after=8))
    with pytest.raises(InputError, match="decoding failed after 8 frames: RuntimeError: CUDA_ERROR_LAUNCH_FAILED"):
        list(source)
    ten_bit = [np.zeros((72, 64), np.uint16)]
    with pytest.raises(InputError, match="not 8-bit NV12"):
        list(NvdecSource(path, device=warp_cpu(), codec=StandInCodec(ten_bit)))


def run_cli(args, capsys):
    status = main(["detect", *args, "--no-progress"])
    return status, capsys.readouterr().err.strip().splitlines()


def test_command_line_refusals(tmp_path, capsys, monkeypatch):
    video = tmp_path / "clip.avi"
    from bbme.video import VideoFileWriter

    with VideoFileWriter(video, 10) as writer:
        for frame in SyntheticClip(3, height=48, width=64):
            writer.write(frame)
    monkeypatch.setitem(sys.modules, "PyNvVideoCodec", None)  # as where it is not installed
    status, lines = run_cli([str(video), "--decode", "nvdec"], capsys)
    assert status == 1 and len(lines) == 1 and "pip install 'bbme[nvdec]'" in lines[0]
    status, lines = run_cli(["0", "--decode", "nvdec"], capsys)
    assert status == 2 and lines == ["bbme: --decode nvdec reads video files; 0 is a camera"]
    status, lines = run_cli([str(tmp_path), "--decode", "nvdec"], capsys)
    assert status == 2 and lines[0].endswith("is images")
    monkeypatch.setitem(sys.modules, "PyNvVideoCodec", StandInCodec([np.zeros((72, 64), np.uint8)]))
    status, lines = run_cli([str(video), "--decode", "nvdec", "--backend", "numpy"], capsys)
    assert status == 2 and lines == ["bbme: --decode nvdec needs a Warp CUDA backend (warp:cuda:N) to read the "
                                     "decoded frames on the GPU, got --backend numpy"]
    if not any(n.startswith("warp:cuda") for n in bbme.backends()):
        status, lines = run_cli([str(video), "--decode", "nvdec"], capsys)
        assert status == 1 and "needs a CUDA GPU, and backend 'auto' found none here" in lines[-1]
    with pytest.raises(SystemExit) as bad_choice:
        main(["detect", str(video), "--decode", "gpu"])
    assert bad_choice.value.code == 2


def test_real_clip_on_the_gpu(tmp_path):
    cuda = [n for n in bbme.backends() if n.startswith("warp:cuda")]
    if not cuda:
        pytest.skip("no Warp CUDA backend here")
    pytest.importorskip("PyNvVideoCodec", reason="PyNvVideoCodec is not installed (pip install 'bbme[nvdec]')")
    path = skip_without_data("fastmcd_woman/woman.mp4")
    out = tmp_path / "frames.jsonl"
    assert main(["detect", str(path), "--decode", "nvdec", "--backend", cuda[0], "--json", str(out),
                 "--max-frames", "60", "--no-progress"]) == 0
    assert len(out.read_text().splitlines()) == 59
    # The decoded frames are those OpenCV decodes, but for the YUV conversion's rounding.
    from bbme.backends import get_backend
    from bbme.sources.nvdec import NvdecSource

    source = NvdecSource(path, device=get_backend(cuda[0]).device)
    capture = cv2.VideoCapture(str(path))
    for index, frame in zip(range(10), source):
        ok, host = capture.read()
        assert ok and np.abs(frame.numpy().astype(int) - host).mean() < 3, index
