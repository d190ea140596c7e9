"""What a reader saw besides frames: skipped lines or objects, and where it stopped."""

from __future__ import annotations

from dataclasses import dataclass, field

MAX_EXAMPLES = 5


@dataclass
class ReadReport:
    """Bookkeeping of one file's read, filled in while its chunks stream.

    ``error`` is set when reading stopped before the end of the file (a truncated or
    corrupted tail): the frames read before it are kept and delivered.
    """

    path: str
    format: str = ""
    frames: int = 0
    skipped: dict[str, int] = field(default_factory=dict)
    examples: list[str] = field(default_factory=list)
    error: str | None = None
    note: str | None = None  # how the file was read, when not the usual way (one line)

    def skip(self, reason: str, n: int = 1, example: str | None = None) -> None:
        if n <= 0:
            return
        self.skipped[reason] = self.skipped.get(reason, 0) + int(n)
        if example is not None and len(self.examples) < MAX_EXAMPLES:
            self.examples.append(example)

    @property
    def n_skipped(self) -> int:
        return sum(self.skipped.values())

    def summary(self) -> str:
        parts = [f"{self.frames} frames ({self.format})"]
        if self.skipped:
            parts.append(
                "skipped " + ", ".join(f"{n} {why}" for why, n in sorted(self.skipped.items()))
            )
        if self.note:
            parts.append(self.note)
        if self.error:
            parts.append(f"stopped early: {self.error}")
        return "; ".join(parts)
