"""Tallies shared by the benchmarks: read / misread / refused and time percentiles."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Tally:
    name: str
    read: int = 0
    misread: int = 0
    refused: int = 0
    seconds: list[float] = field(default_factory=list)

    def add(self, found: bool, correct: bool, seconds: float) -> None:
        self.seconds.append(seconds)
        if not found:
            self.refused += 1
        elif correct:
            self.read += 1
        else:
            self.misread += 1

    @property
    def total(self) -> int:
        return self.read + self.misread + self.refused

    def percentile(self, q: float) -> float:
        if not self.seconds:
            return float("nan")
        ordered = sorted(self.seconds)
        index = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
        return ordered[index]

    def line(self) -> str:
        return (f"{self.name:<28} {self.total:>5} images: {self.read:>5} read, {self.misread:>3} misread, "
                f"{self.refused:>5} refused; median {self.percentile(50) * 1000:7.1f} ms, "
                f"p95 {self.percentile(95) * 1000:7.1f} ms per image")
