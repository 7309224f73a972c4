"""Outputs never destroy inputs, and never look complete before they are.

Two rules for everything bbme writes (annotated videos, panels, JSON lines,
and any later output such as a batch folder or an evaluation file):

* :func:`check_outputs`, called before any input or output is opened,
  refuses an output that is an input: the same path, a symbolic link to it,
  a hard link (the same inode on the same device), a folder holding an
  input, or a name an input image pattern would read; and two outputs that
  are one file;
* a file is written under a temporary name beside its final one
  (:func:`partial_path`: hidden, unique, created exclusively) and moved into
  place by :func:`publish` only once complete: an atomic rename, after the
  data reached the disk. An interrupted run leaves at most a hidden
  ``.NAME.XXXXXXXX.partial.EXT`` file and the earlier output, if any, as it
  was; :func:`discard` removes a partial that is not wanted.
"""

from __future__ import annotations

import errno
import os
import re
import secrets
from pathlib import Path
from typing import Iterable, Mapping, Union

__all__ = ["OutputError", "check_outputs", "partial_path", "publish", "discard", "sync", "pattern_regex"]

PathLike = Union[str, os.PathLike]


class OutputError(RuntimeError):
    """An output path cannot be written, or writing it would destroy an input."""


_PRINTF = re.compile(r"%(0?\d*)d")


def pattern_regex(name: str) -> re.Pattern | None:
    """The regular expression of file names a printf image pattern (``%05d.jpg``) reads; ``None`` if no pattern."""
    if not _PRINTF.search(name):
        return None
    parts, last = [], 0
    for match in _PRINTF.finditer(name):
        parts.append(re.escape(name[last:match.start()]))
        parts.append(r"\d+")  # any number: wider than the pattern reads, never narrower
        last = match.end()
    parts.append(re.escape(name[last:]))
    return re.compile("".join(parts))


def _labelled(paths, what: str) -> list[tuple[str, Path]]:
    """``(label, path)`` pairs from a mapping of labels to paths or an iterable of paths; ``None`` skipped."""
    if isinstance(paths, Mapping):
        items = list(paths.items())
    elif isinstance(paths, (str, os.PathLike)):
        raise TypeError(f"{what} must be an iterable or mapping of paths, got the single path {paths!r}")
    else:
        items = [(None, p) for p in paths]
    out = []
    for label, path in items:
        if path is None or isinstance(path, (bool, int)):  # camera indices read no file
            continue
        if not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"{what} must hold paths, got {type(path).__name__} {path!r}")
        out.append((str(label) if label is not None else os.fspath(path), Path(path)))
    return out


def _real(path: Path) -> Path:
    return Path(os.path.realpath(path))


def _same(a: Path, b: Path) -> bool:
    """True when ``a`` and ``b`` name one file or folder: by path, link or inode."""
    try:
        return os.path.samefile(a, b)  # both exist: same device and inode, links followed
    except OSError:
        return _real(a) == _real(b)  # one is not there (yet): the paths they resolve to


def _inside(item: Path, folder: Path) -> bool:
    """True when ``item`` lies somewhere inside the existing folder ``folder``."""
    if not folder.is_dir():
        return False
    for parent in _real(item).parents:
        if _same(parent, folder):
            return True
    return False


def _expand(label: str, path: Path) -> list[tuple[str, Path]]:
    """An input and what it reads: a printf pattern stands for every file of its folder it matches."""
    regex = pattern_regex(path.name)
    if regex is None:
        return [(label, path)] if path.exists() or path.is_symlink() else []
    folder = path.parent if str(path.parent) else Path(".")
    try:
        names = sorted(p for p in folder.iterdir() if regex.fullmatch(p.name))
    except OSError:
        return []
    return [(f"{label} ({p.name})", p) for p in names]


def check_outputs(inputs: Iterable[PathLike] | Mapping[str, PathLike],
                  outputs: Iterable[PathLike] | Mapping[str, PathLike]) -> None:
    """Refuse, before anything is opened, outputs that would overwrite an input or each other.

    Parameters
    ----------
    inputs : iterable of path, or mapping of label to path
        What will be read: files, folders, or printf image patterns
        (``frames/%05d.jpg``, standing for the files it matches). ``None``
        and camera indices (ints) are skipped, as are paths that do not
        exist (there is nothing there to lose).
    outputs : iterable of path, or mapping of label to path
        What will be written, files or folders, existing or not. A mapping's
        labels (``{"--out": path}``) name the outputs in the messages.

    Raises
    ------
    OutputError
        One line naming the output and the input (or the other output) it
        would destroy: same file by path, symbolic or hard link; an existing
        output folder that holds an input; an output name that an input
        pattern reads; two outputs naming one file.
    TypeError
        If ``inputs`` or ``outputs`` is not a collection of paths.
    """
    sources = [item for label, path in _labelled(inputs, "inputs") for item in _expand(label, path)]
    patterns = [(label, Path(p).parent, pattern_regex(Path(p).name)) for label, p in _labelled(inputs, "inputs")
                if pattern_regex(Path(p).name) is not None]
    targets = _labelled(outputs, "outputs")
    for out_label, out in targets:
        for in_label, source in sources:
            if _same(out, source):
                what = "folder" if source.is_dir() else "file"
                raise OutputError(f"{out_label} {out} is the input {in_label} (the same {what}); "
                                  f"writing it would destroy the input: choose another output path")
            if _inside(source, out):
                raise OutputError(f"{out_label} {out} is a folder holding the input {in_label}; "
                                  f"writing into it could destroy the input: choose another folder")
        for in_label, folder, regex in patterns:
            if regex.fullmatch(out.name) and _same(out.parent if str(out.parent) else Path("."), folder):
                raise OutputError(f"{out_label} {out} is a name the input pattern {in_label} reads; "
                                  f"choose another output path")
    for i, (label_a, a) in enumerate(targets):
        for label_b, b in targets[i + 1:]:
            if _same(a, b):
                raise OutputError(f"{label_a} and {label_b} name the same path {a}; outputs need different paths")


def partial_path(final: PathLike) -> Path:
    """A new, empty, hidden file beside ``final`` to write it under: ``.NAME.XXXXXXXX.partial.EXT``.

    The extension is kept (writers such as OpenCV's choose the container by
    it). Created exclusively with the usual permissions (the umask applies),
    so the published file gets them too.

    Raises
    ------
    OutputError
        If the folder cannot take a new file.
    """
    final = Path(final)
    folder = final.parent if str(final.parent) else Path(".")
    for _ in range(100):
        candidate = folder / f".{final.name}.{secrets.token_hex(4)}.partial{final.suffix}"
        try:
            fd = os.open(candidate, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            continue
        except OSError as exc:
            raise OutputError(f"cannot write {final}: {exc.strerror or exc}") from None
        os.close(fd)
        return candidate
    raise OutputError(f"cannot write {final}: no free temporary name in {folder}")


def sync(path: PathLike) -> None:
    """Flush the file or folder ``path`` to the disk (where the filesystem can)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.EBADF, errno.EROFS):  # not every filesystem syncs
            raise
    finally:
        os.close(fd)


def publish(partial: PathLike, final: PathLike, *, sync_folder: bool = True) -> Path:
    """Move the complete file ``partial`` onto ``final``, replacing what was there, atomically.

    The data is flushed to the disk first and the folder afterwards (unless
    ``sync_folder`` is false, for a caller that publishes many files and
    syncs their folder once), so ``final`` is either the old file or the
    whole new one, also after a crash.
    """
    partial, final = Path(partial), Path(final)
    try:
        sync(partial)
        os.replace(partial, final)
    except OSError as exc:
        raise OutputError(f"cannot write {final}: {exc.strerror or exc}") from None
    if sync_folder:
        sync(final.parent if str(final.parent) else Path("."))
    return final


def discard(partial: PathLike) -> None:
    """Remove a partial file (or an empty partial folder) that will not be published; missing is fine."""
    partial = Path(partial)
    try:
        if partial.is_dir() and not partial.is_symlink():
            partial.rmdir()
        else:
            partial.unlink()
    except FileNotFoundError:
        pass
