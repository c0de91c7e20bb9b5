"""Tallies shared by the benchmarks: read / misread / refused and time percentiles."""

from __future__ import annotations

from dataclasses import dataclass, field


def percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile (nearest rank) of ``values``; NaN when empty."""
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))]


def _or_none(value: float) -> float | None:
    return None if value != value else value  # NaN (no images) → null in JSON


@dataclass
class Tally:
    """Outcomes of one benchmark set. ``seconds`` per image (decode time, file reading
    excluded), ``read_seconds``/``refused_seconds`` the same split by outcome;
    ``candidate_right``: images whose best candidate string was the truth, reported or not."""

    name: str
    read: int = 0
    misread: int = 0
    refused: int = 0
    candidate_right: int = 0
    seconds: list[float] = field(default_factory=list)
    read_seconds: list[float] = field(default_factory=list)
    refused_seconds: list[float] = field(default_factory=list)

    def add(self, found: bool, correct: bool, seconds: float, candidate_right: bool = False) -> None:
        self.seconds.append(seconds)
        self.candidate_right += bool(candidate_right)
        if not found:
            self.refused += 1
            self.refused_seconds.append(seconds)
        else:
            self.read_seconds.append(seconds)
            if correct:
                self.read += 1
            else:
                self.misread += 1

    def merge(self, other: "Tally") -> None:
        """Add ``other``'s images to this tally."""
        self.read += other.read
        self.misread += other.misread
        self.refused += other.refused
        self.candidate_right += other.candidate_right
        self.seconds += other.seconds
        self.read_seconds += other.read_seconds
        self.refused_seconds += other.refused_seconds

    @property
    def total(self) -> int:
        return self.read + self.misread + self.refused

    def percentile(self, q: float) -> float:
        return percentile(self.seconds, q)

    def to_dict(self) -> dict:
        return {"set": self.name, "images": self.total, "correct": self.read, "misread": self.misread,
                "refused": self.refused, "candidate_right": self.candidate_right,
                "median_s": _or_none(self.percentile(50)), "p95_s": _or_none(self.percentile(95)),
                "median_found_s": _or_none(percentile(self.read_seconds, 50)),
                "median_refused_s": _or_none(percentile(self.refused_seconds, 50))}

    def line(self) -> str:
        def ms(value: float) -> str:
            return "–" if value != value else f"{value * 1000:.1f} ms"

        return (f"{self.name:<28} {self.total:>5} images: {self.read:>5} read, {self.misread:>3} misread, "
                f"{self.refused:>5} refused; median {ms(self.percentile(50)):>9}, "
                f"p95 {ms(self.percentile(95)):>9} per image "
                f"(found {ms(percentile(self.read_seconds, 50))}, refused {ms(percentile(self.refused_seconds, 50))})")
