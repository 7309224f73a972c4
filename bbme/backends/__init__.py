"""The registry of backends.

``FAMILIES`` is the one table of backend families; each family's module is
imported only when a name of that family is asked for, so ``import bbme``
stays light and a missing optional package only affects its own family.
"""

from __future__ import annotations

import logging
import re
import warnings
from functools import lru_cache

from .base import Backend, BackendUnavailableError, Stream, load_object

__all__ = [
    "FAMILIES", "Backend", "Stream", "BackendUnavailableError", "backends", "unavailable",
    "get_backend", "family_of", "variants", "resolve",
]

log = logging.getLogger("bbme")

#: family prefix -> "module:BackendClass". A backend name is the family,
#: optionally followed by ``:device`` (``warp:cuda:0``, ``opencl:0:1``).
FAMILIES: dict[str, str] = {
    "numpy": "bbme.backends.numpy_backend:NumpyBackend",
    "warp": "bbme.backends.warp:WarpBackend",
    "opencl": "bbme.backends.opencl:OpenCLBackend",
    "opencv-stereobm": "bbme.backends.stereobm:StereoBMBackend",
    "opencv-dis": "bbme.backends.dis:DISBackend",
    "opencv-sad": "bbme.backends.sad:OpenCVSADBackend",
}


def family_of(name: str) -> type[Backend]:
    """The backend class of ``name``'s family; ``ValueError`` for an unknown family."""
    if not isinstance(name, str):
        raise TypeError(f"backend must be a string, got {type(name).__name__} {name!r}")
    family = name.split(":", 1)[0]
    if family not in FAMILIES:
        raise ValueError(
            f"backend must be 'auto' or start with one of {sorted(FAMILIES)}, got {name!r}"
        )
    return load_object(FAMILIES[family])


@lru_cache(maxsize=None)
def _probe(family: str) -> tuple[tuple[str, ...], tuple[tuple[str, str], ...]]:
    try:
        names, reasons = load_object(FAMILIES[family]).probe()
    except Exception as exc:  # a broken install or driver must not hide the other families
        names, reasons = [], {family: f"probing failed: {type(exc).__name__}: {exc}"}
    return tuple(names), tuple(reasons.items())


def backends() -> list[str]:
    """Backend names usable here, each a valid ``backend=`` value.

    In registry order (the reference, the kernel families, comparison
    engines); within a family, GPUs first.
    """
    out = []
    for family in FAMILIES:
        out.extend(_probe(family)[0])
    return out


def unavailable() -> dict[str, str]:
    """Backend names (or patterns such as ``warp:cuda:N``) that cannot run here, with the reason."""
    out = {}
    for family in FAMILIES:
        out.update(dict(_probe(family)[1]))
    return out


def variants(name: str) -> list[str]:
    """Kernel variant names of backend ``name``, the default first."""
    backend = get_backend(name)
    default = backend.default_variant
    return [default] + [v for v in backend.variants() if v != default]


#: What ``auto`` prefers: any GPU before any CPU, then the families in the order
#: measured fastest on that kind of device (bench/results/: on a 2-core CPU,
#: OpenCL's ``cpu`` variant on PoCL runs several times faster than Warp's CPU path).
AUTO_PREFERENCE: dict[str, tuple[str, ...]] = {
    "gpu": ("warp", "opencl"),
    "cpu": ("opencl", "warp"),
}


def _first_clause(reason: str) -> str:
    """A reason's first clause, for a one-line note (``bbme backends`` gives it whole)."""
    return re.split(r" \(|; ", reason, maxsplit=1)[0]


def resolve(name: str = "auto") -> tuple[Backend, str | None]:
    """Turn a ``backend=`` value into a backend.

    Returns ``(backend, note)``; ``note`` says why ``auto`` fell back to a CPU
    backend (the caller warns with it), else ``None``.
    """
    if name != "auto":
        return get_backend(name), None
    candidates = [get_backend(n) for n in backends()]
    chosen = get_backend("numpy")
    for kind, families in AUTO_PREFERENCE.items():
        found = [b for f in families for b in candidates if b.family == f and b.kind == kind and b.exact
                 and not b.comparison]
        if found:
            chosen = found[0]
            break
    note = None
    if chosen.kind != "gpu":
        gpu_families = {f for families in AUTO_PREFERENCE.values() for f in families}
        why = "; ".join(f"{k}: {_first_clause(v)}" for k, v in unavailable().items()
                        if k.split(":", 1)[0] in gpu_families) or "no GPU device was found"
        note = f"bbme: backend='auto' found no GPU and runs on the CPU with {chosen.name!r} ({why})"
    log.info("bbme: backend='auto' chose %s (%s)", chosen.name, chosen.description)
    return chosen, note


@lru_cache(maxsize=None)
def _open(name: str) -> Backend:
    return family_of(name).open(name)


def get_backend(name: str) -> Backend:
    """The backend called ``name`` (not ``auto``; see :func:`resolve`)."""
    family_of(name)  # validates the type and family before any import of drivers
    return _open(name)


def warn_fallback(note: str | None, stacklevel: int = 3) -> None:
    if note:
        warnings.warn(note, RuntimeWarning, stacklevel=stacklevel)
