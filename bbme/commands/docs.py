"""Where the documents the help refers to are, in this installation (the wheel ships them as ``bbme.docs``)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["shipped_doc"]


def shipped_doc(name: str) -> str:
    """The path of the document ``name`` (``STEERING.md``) as installed, or in the source tree."""
    try:
        path = resources.files("bbme.docs") / name
        if path.is_file():
            return str(path)
    except (ModuleNotFoundError, TypeError):
        pass
    source = Path(__file__).resolve().parents[2] / "docs" / name  # an editable install or a checkout
    return str(source) if source.is_file() else f"docs/{name}"
