"""Files that are never left half-written, and output paths checked before any work.

* ``atomic_file(path)``: a temporary file beside ``path`` that replaces it only once complete; the one atomic
  writer of the package (``write_text_atomic``, the models' saves, ``evaluations.npz``, the ledger...);
* ``AtomicSaves``: SB3 algorithms whose ``save`` and ``save_replay_buffer`` write that way (``agents.residual``'s
  ``ALGOS`` are built on it, so SB3's own callbacks write atomically too);
* ``output_file``, ``output_dir``: a CLI flag's path checked before the work starts.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from .errors import CLIError

__all__ = ["atomic_file", "write_text_atomic", "write_bytes_atomic", "AtomicSaves", "output_file", "output_dir"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def read_only(path: Path) -> bool:
    """Whether ``path`` exists and its user may not replace it: by its access or by its mode bits (root may
    write any file, and a mode of 444 still says not to)."""
    return path.exists() and not (os.access(path, os.W_OK) and path.stat().st_mode & 0o222)


@contextlib.contextmanager
def atomic_file(path: str | Path):
    """Yield a temporary path beside ``path`` (same folder and suffix) to write; on success it replaces
    ``path`` with the mode a plain ``open()`` would give (an existing file's own), on any failure it is
    removed and ``path`` keeps what it held. A file the user cannot write is refused, not replaced
    (``PermissionError``)."""
    path = Path(path)
    if read_only(path):
        raise PermissionError(f"{path} is read-only; it is not replaced")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        mode = path.stat().st_mode & 0o777 if path.exists() else 0o666 & ~_umask()
        os.chmod(tmp, mode)  # mkstemp makes 0600
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through ``atomic_file``: an interrupted or failed write never leaves a
    truncated file under the real name."""
    with atomic_file(path) as tmp:
        tmp.write_text(text)


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """``write_text_atomic`` for bytes."""
    with atomic_file(path) as tmp:
        tmp.write_bytes(data)


def _with_suffix(path, suffix: str) -> Path:
    """SB3's rule: a path without a suffix gets ``suffix``."""
    path = Path(path)
    return path if path.suffix else path.with_suffix(suffix)


class AtomicSaves:
    """Mixin for SB3 algorithms: ``save`` and ``save_replay_buffer`` write atomically (``atomic_file``)."""

    def save(self, path, *args, **kwargs) -> None:
        if not isinstance(path, (str, os.PathLike)):  # a file object: the caller owns it
            return super().save(path, *args, **kwargs)
        with atomic_file(_with_suffix(path, ".zip")) as tmp:
            super().save(tmp, *args, **kwargs)

    def save_replay_buffer(self, path) -> None:
        if not isinstance(path, (str, os.PathLike)):
            return super().save_replay_buffer(path)
        with atomic_file(_with_suffix(path, ".pkl")) as tmp:
            super().save_replay_buffer(tmp)


def _writable_ancestor(path: Path, flag: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable folder (missing ones are made later)."""
    ancestor = next(a for a in (path.parent, *path.parent.parents) if a.exists())
    if not ancestor.is_dir():
        raise CLIError(f"{flag}: {ancestor} is a file, so {path} cannot be written")
    if not os.access(ancestor, os.W_OK):
        raise CLIError(f"{flag}: {ancestor} is not writable")


def output_file(path: str | Path, flag: str) -> Path:
    """Check, before any work, that a file can be written at ``path`` (given with the CLI flag ``flag``)."""
    path = Path(path)
    if path.is_dir():
        raise CLIError(f"{flag}: {path} is a folder; give a file path")
    if read_only(path):
        raise CLIError(f"{flag}: {path} is read-only; it is not replaced")
    _writable_ancestor(path, flag)
    return path


def output_dir(path: str | Path, flag: str) -> Path:
    """Check, before any work, that ``path`` is or can become a writable folder."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise CLIError(f"{flag}: {path} is a file; give a folder")
    if path.is_dir():
        if not os.access(path, os.W_OK):
            raise CLIError(f"{flag}: {path} is not writable")
    else:
        _writable_ancestor(path, flag)
    return path
