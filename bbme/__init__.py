"""bbme: moving-obstacle detection for a mobile robot with one camera.

Block-based motion estimation after Kim & Do (IRIS 2012): each block of the
current frame is searched for horizontally in the previous frame; blocks that
move faster than the bulk of the image (the motion histogram's peak) are
obstacles. The pipeline runs in Warp and OpenCL kernels, bit-exact with the
NumPy reference in :mod:`bbme.reference`.
"""

from .backends import BackendUnavailableError, backends, unavailable, variants
from .detector import BatchDetector, Detector, block_match
from .multidevice import MultiDeviceBatch
from .params import Params
from .presets import PRESETS, Preset
from .result import Obstacle, Result
from .stages.tracking import Track
from .steering import Decision, Steering, steer

__version__ = "0.1.0"

__all__ = [
    "Detector", "BatchDetector", "MultiDeviceBatch", "block_match", "backends", "unavailable", "variants",
    "Params", "Preset", "PRESETS", "Result", "Obstacle", "Track", "BackendUnavailableError", "steer", "Steering",
    "Decision",
    "__version__",
]
