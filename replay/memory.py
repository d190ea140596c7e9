"""How a replay process takes its memory: freed chunk buffers are reused, not re-faulted.

A replay allocates the same few large arrays for every chunk (frames, the sampler's
block, the verdict columns, Arrow buffers) and frees them a chunk later. By default
glibc returns every block above its mmap threshold to the kernel when it is freed, and
numpy asks for transparent huge pages for every array of 4 MiB or more, so each chunk
faulted in fresh zeroed memory again, 2 MiB pages whose allocation makes the kernel
compact memory when the machine is busy: 0.5-1 s of system CPU in a 1.6 s replay (1 h
MCAP, all five systems, load ~5), 0.15-0.3 s without it. :func:`reuse_freed_memory`
keeps freed blocks below 32 MiB in the heap for the next chunk and turns numpy's huge
page request off, for this process only (the replay command calls it; the library
never does). Where the C library is not glibc nothing changes.
"""

from __future__ import annotations

import sys

M_TRIM_THRESHOLD = -1   # glibc's mallopt parameters (malloc.h)
M_MMAP_THRESHOLD = -3
KEEP_BLOCKS_BELOW = 32 << 20   # glibc's largest mmap threshold on 64-bit
TRIM_ABOVE = 1 << 30           # free heap kept before any is returned to the kernel


def reuse_freed_memory() -> bool:
    """Make this process reuse freed large blocks; True where that was applied."""
    try:
        from numpy._core import multiarray

        multiarray._set_madvise_hugepage(False)
    except (ImportError, AttributeError):  # another numpy: its default stays
        pass
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
        gnu = libc.gnu_get_libc_version  # glibc only (musl has a mallopt that does nothing)
    except (OSError, AttributeError):
        return False
    del gnu
    return bool(mallopt(M_MMAP_THRESHOLD, KEEP_BLOCKS_BELOW)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_ABOVE))
