"""The outcome of decoding one photo."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

BLANK_REASON = "the string holds no 1: coding layers all of one thickness, as a print without a tag shows"


def vote_confidence(agreement: float, margin: float, exact: int, share: float) -> float:
    """Confidence in [0, 1] of a bitwise vote: its weakest bit's agreement, × min(1, 0.5 +
    the weakest bit's margin), × (1 − 2^−exact) for the independent strings (starts or
    sites) that read exactly the voted bits, × min(1, 1.5 × the share of strings on its length)."""
    return agreement * min(1.0, 0.5 + margin) * (1 - 0.5 ** exact) * min(1.0, 1.5 * share)


@dataclass
class DecodeResult:
    """What the decoder read, or why it abstained.

    ``bits``: the framed payload bits (ID, then check/parity bits) in printed order, or "";
    ``id``: the ID (most significant bit first) or None; ``check``: "ok", "failed" or "none";
    ``confidence`` in [0, 1]; ``paths``: decoding paths that voted for the answer;
    ``seconds``: decode time (file reading excluded); ``reason``: why nothing was found.
    ``stages`` holds diagnostics (estimated M, layer width, working scale, counts);
    ``detail`` holds arrays for the overlay and is not serialised.
    """

    found: bool
    bits: str = ""
    id: int | None = None
    check: str = "none"
    confidence: float = 0.0
    paths: int = 0
    seconds: float = 0.0
    reason: str = ""
    file: str | None = None
    format: dict | None = None
    stages: dict = field(default_factory=dict)
    detail: Any = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """A JSON-ready dict (the ``--json`` output)."""
        return {
            "file": self.file,
            "found": self.found,
            "bits": self.bits,
            "id": self.id,
            "check": self.check,
            "confidence": round(float(self.confidence), 4),
            "paths": int(self.paths),
            "seconds": round(float(self.seconds), 4),
            "reason": self.reason or None,
            "format": self.format,
            "stages": rounded(self.stages),
        }


def rounded(value, digits: int = 4):
    """``value`` with every float in it (in dicts, lists, tuples) rounded to ``digits``: the
    stages keep the vote's statistics exact, the ``--json`` output need not."""
    if isinstance(value, float):
        return round(value, digits)
    if isinstance(value, dict):
        return {k: rounded(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [rounded(v, digits) for v in value]
    return value
