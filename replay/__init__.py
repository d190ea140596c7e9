"""Log replay: CAN logs and MCAP files through the diagnosis, fast.

``read_frames(path, chunk=...)`` yields the frames of any supported log as
FRAME_DTYPE arrays; ``replay(path, system=...)`` runs them through the same decode,
sampler and C step as the ECU node and returns the verdict table; the log readers and
writers live in :mod:`hybridiag.formats`.
"""

from __future__ import annotations

from hybridiag.formats.registry import read_frames
from hybridiag.formats.report import ReadReport

__all__ = ["read_frames", "ReadReport", "replay"]


def __getattr__(name: str):
    # lazy: the pipeline pulls in the C extension and the codec
    if name == "replay":
        from .pipeline import replay

        return replay
    raise AttributeError(name)
