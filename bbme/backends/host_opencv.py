"""What the comparison engines built from OpenCV on the host share: one name, no device, a probe for cv2."""

from __future__ import annotations

from typing import ClassVar

from .base import Backend, BackendUnavailableError

__all__ = ["HostOpenCVBackend"]


class HostOpenCVBackend(Backend):
    """A comparison engine from OpenCV on the host's CPU, named by its family alone.

    Subclasses set ``family``, ``VARIANTS``, ``engine`` (how the description
    names what OpenCV computes) and, where the engine needs a part of OpenCV
    that not every build has, ``needs``: the ``cv2`` attribute and how to
    name it in the reason it is missing.
    """

    comparison = True
    engine: ClassVar[str] = ""
    needs: ClassVar[tuple[str, str] | None] = None

    @classmethod
    def probe(cls):
        try:
            import cv2
        except ImportError as exc:
            return [], {cls.family: f"OpenCV is not importable ({exc}); install opencv-python-headless"}
        if cls.needs is not None and not hasattr(cv2, cls.needs[0]):
            return [], {cls.family: f"this OpenCV {cv2.__version__} build has no {cls.needs[1]}"}
        return [cls.family], {}

    @classmethod
    def open(cls, name):
        if name != cls.family:
            raise ValueError(f"backend {cls.family!r} takes no device, got {name!r}")
        names, reasons = cls.probe()
        if not names:
            raise BackendUnavailableError(reasons[cls.family])
        import cv2

        return cls(cls.family, kind="cpu",
                   description=f"OpenCV {cv2.__version__} {cls.engine} on the host ({cv2.getNumThreads()} threads)")
