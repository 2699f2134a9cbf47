"""Files the programs read and the service keeps: read within a bound, replaced atomically.

Reading (:func:`read_bounded`): a regular file only, at most a given size, opened
non-blocking so that a FIFO can never hang the reader, and its type, size and (for a secret)
mode checked on the open descriptor before a byte is read. A FIFO, a device (``/dev/zero``),
a directory, or a symlink to any of them is refused; so is a file larger than the bound, from
its size alone. The config loader and every file of the state directory read through it.

Writing (:func:`write_atomic`): a temporary file beside the target, fsync, rename, fsync the
directory. A reader (or a restart after SIGKILL or power loss) sees either the old file or the
new one, never a half-written one.

A state file that is refused is renamed aside (:func:`set_aside`, ``NAME.corrupt-N``) rather
than deleted or overwritten, so nothing is lost and the next start does not meet it again.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path

from autopilot.errors import AutopilotError

TEMP_SUFFIX = ".tmp"
READ_CHUNK = 1 << 16
SET_ASIDE_MAX = 1000
"""Copies of one refused file kept aside at most (``NAME.corrupt-1`` … ``-999``)."""
PRIVATE_BITS = stat.S_IRWXG | stat.S_IRWXO


class FileRefusedError(AutopilotError):
    """A file that cannot be read as asked, and why (the reason never quotes the content)."""

    def __init__(self, path: str | Path, reason: str, missing: bool = False) -> None:
        self.path = str(path)
        self.reason = reason
        self.missing = missing
        """There is no such file (for a store: nothing was ever saved, not a refusal)."""
        super().__init__(f"{path}: {reason}")


def read_bounded(path: str | Path, max_bytes: int, private: bool = False) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes``, or :class:`FileRefusedError`.

    ``private``: the file must not be accessible by group or others (a key); its mode is
    checked before anything is read from it.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OSError as exc:
        missing = isinstance(exc, FileNotFoundError)
        raise FileRefusedError(path, f"cannot read file: {exc.strerror or exc}", missing) from None
    try:
        status = os.fstat(fd)
        if not stat.S_ISREG(status.st_mode):
            raise FileRefusedError(path, "cannot read file: not a regular file")
        if private and status.st_mode & PRIVATE_BITS:
            mode = stat.S_IMODE(status.st_mode)
            raise FileRefusedError(
                path, f"accessible by group or others (mode {mode:04o}): chmod 600 it"
            )
        if status.st_size > max_bytes:
            raise FileRefusedError(path, f"file is larger than {max_bytes} bytes")
        chunks: list[bytes] = []
        size = 0
        while size <= max_bytes:  # the file may grow after fstat: the bound holds anyway
            chunk = os.read(fd, min(READ_CHUNK, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise FileRefusedError(path, f"cannot read file: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if size > max_bytes:
        raise FileRefusedError(path, f"file is larger than {max_bytes} bytes")
    return b"".join(chunks)


def set_aside(path: str | Path) -> str:
    """Rename a refused file to the first free ``NAME.corrupt-N``; says where it went (or why
    it could not be moved, which is reported, never raised: a start must not fail on it)."""
    target = Path(path)
    for n in range(1, SET_ASIDE_MAX):
        kept = target.with_name(f"{target.name}.corrupt-{n}")
        if not os.path.lexists(kept):
            break
    else:
        return f"not moved aside: {SET_ASIDE_MAX - 1} copies are kept already"
    try:
        os.rename(target, kept)
    except OSError as exc:
        return f"could not be moved aside: {exc.strerror or exc}"
    return f"kept as {kept.name}"


def _temp_prefix(target: Path) -> str:
    return f".{target.name}."


def write_atomic(path: str | Path, data: bytes) -> None:
    """Replace ``path`` with ``data`` atomically; raises OSError if the directory is unwritable."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(
        prefix=_temp_prefix(target), suffix=TEMP_SUFFIX, dir=target.parent
    )
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
    directory = os.open(target.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)


def remove_stale_temporaries(path: str | Path) -> list[Path]:
    """Delete temporary files an interrupted :func:`write_atomic` of ``path`` left; returns them."""
    target = Path(path)
    removed = []
    for stale in target.parent.glob(f"{_temp_prefix(target)}*{TEMP_SUFFIX}"):
        # Gone already, or a read-only state directory: a leftover is harmless, a crash is not.
        with contextlib.suppress(OSError):
            stale.unlink()
            removed.append(stale)
    return removed
