"""``bbme detect --decode``: where the input video is decoded (OpenCV on the CPU, or NVDEC on the GPU).

With ``--decode nvdec`` the frames stay on the GPU (:mod:`bbme.sources.nvdec`):
the detector must run on a Warp CUDA backend of the decoding device, and
the input must be a video file. Every problem is one line and an exit
status: 2 for options that cannot go together, 1 for what this machine
lacks (the library, a GPU).
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from ..backends import BackendUnavailableError, resolve
from ..sources import BAG_SUFFIXES, InputError, is_bag

__all__ = ["DECODERS", "add_decode_argument", "open_nvdec_or_error", "host_image"]

DECODERS = ("cpu", "nvdec")


def add_decode_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--decode", choices=DECODERS, default="cpu",
                        help="where a video file is decoded: 'cpu' (OpenCV, default) or 'nvdec' (the GPU's "
                             "hardware decoder through PyNvVideoCodec, pip install 'bbme[nvdec]'; the frames stay "
                             "on the GPU; needs a Warp CUDA backend)")


def nvdec_input_problem(spec: str) -> str | None:
    """Why ``spec`` cannot be decoded by NVDEC (a camera, a bag, images), or None."""
    text = os.fspath(spec)
    if text.isdigit() and not os.path.exists(text):
        return "a camera"
    if is_bag(text):
        return f"a bag ({', '.join(BAG_SUFFIXES)})"
    if "%" in os.path.basename(text) or os.path.isdir(text):
        return "images"
    return None


def open_nvdec_or_error(args: argparse.Namespace, error):
    """The NVDEC source of ``args.input`` on the device of ``args.backend``, or the exit status after ``error(line)``."""
    if getattr(args, "topic", None):
        error(f"a topic ({args.topic}) applies only to bags, and --decode nvdec reads video files")
        return 2
    problem = nvdec_input_problem(args.input)
    if problem is not None:
        error(f"--decode nvdec reads video files; {args.input} is {problem}")
        return 2
    from ..sources.nvdec import NvdecSource, _import_codec

    try:
        codec = _import_codec()
    except InputError as exc:
        error(str(exc))
        return 1
    try:
        backend, _ = resolve(args.backend)
    except (TypeError, ValueError) as exc:
        error(f"--backend: {exc}")
        return 2
    except BackendUnavailableError as exc:
        error(str(exc))
        return 1
    if backend.family != "warp" or backend.kind != "gpu":
        if args.backend == "auto":
            error(f"--decode nvdec needs a CUDA GPU, and backend 'auto' found none here (it chose {backend.name!r})")
            return 1
        error(f"--decode nvdec needs a Warp CUDA backend (warp:cuda:N) to read the decoded frames on the GPU, "
              f"got --backend {args.backend}")
        return 2
    args.backend = backend.name  # the detector runs on the decoding device
    try:
        return NvdecSource(args.input, device=backend.device, codec=codec)
    except InputError as exc:
        error(str(exc))
        return 1


def host_image(frame) -> np.ndarray:
    """``frame`` as a host array for drawing: itself, or a copy of a device frame (a Warp array)."""
    return frame if isinstance(frame, np.ndarray) else frame.numpy()
