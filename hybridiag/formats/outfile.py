"""Output files that are safe to ask for: checked before the work, written whole or not at all.

Every command checks its outputs with :func:`check_outputs` before it starts: each path
has a known suffix and a folder that exists (nothing is created for it), a file can
really be made there (a probe file is created and removed: ``os.access`` says yes to
root everywhere, even on /proc or a read-only mount), no output is one of the command's
inputs, and no two outputs are one file. Then :func:`replacing` writes each output
under a temporary name in the same folder and renames it over the path only when it is
complete: a failure, a full disk or a Ctrl-C leaves whatever was there before (and
never deletes a file this run did not create). A path that is a device or a pipe
(``/dev/full``, ``/dev/stdout``) cannot be renamed over and is written in place.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
from collections.abc import Iterable, Iterator

from hybridiag.errors import InputError, OutputError


def _same(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _is_special(path: str) -> bool:
    """An existing path that is not a regular file (a device, a pipe): written in place."""
    try:
        return not stat.S_ISREG(os.stat(path).st_mode)
    except OSError:
        return False


def check_output(path: str | os.PathLike, allowed: tuple[str, ...], what: str,
                 inputs: Iterable[str | os.PathLike] = ()) -> str:
    """The suffix of an output ``path`` after checking, before any work, that it is one
    of ``allowed``, can be created, and is none of ``inputs``; ``what`` names the option
    in the one-line error."""
    path = os.fspath(path)
    if not path.strip():
        raise InputError(f"{what}: empty path")
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in allowed:
        raise InputError(f"{what} {path}: unknown format '{suffix}' (choose from {', '.join(allowed)})")
    if os.path.isdir(path):
        raise InputError(f"{what} {path} is a directory")
    for src in inputs:
        src = os.fspath(src)
        if src and src != "-" and os.path.exists(src) and _same(src, path):
            raise InputError(f"{what} {path} is an input of this run ({src}); it would be overwritten")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise InputError(f"{what} {path}: directory {parent} does not exist")
    if _is_special(path):
        if not os.access(path, os.W_OK):
            raise InputError(f"{what} {path} is not writable")
        return suffix
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise InputError(f"{what} {path} is not writable")
    try:  # the real test: make a file there
        os.remove(_new_file(parent, ".hybridiag-probe-", ""))
    except OSError as e:
        raise InputError(f"{what} {path}: cannot create a file in {parent}: {e.strerror or e}") from None
    return suffix


def check_distinct(outputs: dict[str, str | os.PathLike | None]) -> None:
    """Two outputs of one run on one file: refused (the second would replace the first)."""
    seen: list[tuple[str, str]] = []
    for what, path in outputs.items():
        if not path:
            continue
        path = os.fspath(path)
        for w0, p0 in seen:
            if _same(p0, path) or os.path.abspath(p0) == os.path.abspath(path):
                raise InputError(f"{w0} and {what} are one file ({path}); give each its own")
        seen.append((what, path))


def check_outputs(outputs: dict[str, tuple[str | os.PathLike | None, tuple[str, ...]]],
                  inputs: Iterable[str | os.PathLike] = ()) -> dict[str, str]:
    """:func:`check_output` for every given output ``{option: (path, allowed)}`` and
    :func:`check_distinct` over them; returns ``{option: suffix}``."""
    inputs = [os.fspath(i) for i in inputs if i]
    out = {what: check_output(p, allowed, what, inputs)
           for what, (p, allowed) in outputs.items() if p is not None}
    check_distinct({what: p for what, (p, _) in outputs.items()})
    return out


def disk_error(e: OSError, path: str | os.PathLike, what: str = "writing") -> OutputError:
    """One line for a failed write (ENOSPC, EIO, EACCES ...)."""
    reason = e.strerror or str(e) or type(e).__name__
    if e.errno == errno.ENOSPC:
        reason = "no space left on device"
    return OutputError(f"{what} {os.fspath(path)} failed: {reason}; nothing was written there")


@contextlib.contextmanager
def replacing(path: str | os.PathLike, what: str = "writing") -> Iterator[str]:
    """Yield a temporary path to write; rename it to ``path`` when the block ends well.

    On any exception the temporary file is removed and ``path`` keeps what it had; an
    OSError (a full disk, an I/O error) comes out as one-line :class:`OutputError`.
    """
    path = os.fspath(path)
    if _is_special(path):
        try:
            yield path
        except OSError as e:
            raise disk_error(e, path, what) from None
        return
    parent = os.path.dirname(os.path.abspath(path))
    base = os.path.basename(path)
    stem, suffix = os.path.splitext(base)
    try:
        tmp = _new_file(parent, f".{stem}.", f".part{suffix}")
    except OSError as e:
        raise disk_error(e, path, what) from None
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as e:
        _remove(tmp)
        raise disk_error(e, path, what) from None
    except BaseException:
        _remove(tmp)
        raise


def _new_file(parent: str, prefix: str, suffix: str) -> str:
    """A new empty file ``parent/prefix<random>suffix``, made by this call (O_EXCL), with
    the mode open() gives (what tempfile.mkstemp does, but 0o666 & ~umask, and without
    importing tempfile, shutil and random on every replay)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        name = os.path.join(parent, f"{prefix}{os.urandom(6).hex()}{suffix}")
        try:
            fd = os.open(name, flags, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return name
    raise FileExistsError(errno.EEXIST, "no unused temporary name", os.path.join(parent, prefix))


def _remove(p: str) -> None:
    with contextlib.suppress(OSError):
        os.remove(p)
