"""A check's result, the exit status of a run, and its two renderings (lines for people, JSON)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from enum import IntEnum
from typing import Iterable

#: Each check's name starts with its section; they run and print in this order (a cell's bring-up).
SECTIONS = ("robot", "gripper", "haptic", "camera", "pc", "net")


class Status(IntEnum):
    """Ordered by severity; a run's exit status is its worst check's value."""

    OK = 0
    WARN = 1
    FAIL = 2

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass(frozen=True, slots=True)
class Check:
    """One check: ``name`` (``section.what``), what was found, and what to do (empty when ok)."""

    name: str
    status: Status
    found: str
    fix: str = ""

    @property
    def section(self) -> str:
        return self.name.partition(".")[0]

    def line(self) -> str:
        text = f"{self.status.label:<5} {self.name:<25} {self.found}"
        return f"{text} -> {self.fix}" if self.fix else text

    def as_dict(self) -> dict:
        return {**asdict(self), "status": self.status.label}


def ok(name: str, found: str) -> Check:
    return Check(name, Status.OK, found)


def warn(name: str, found: str, fix: str) -> Check:
    return Check(name, Status.WARN, found, fix)


def fail(name: str, found: str, fix: str) -> Check:
    return Check(name, Status.FAIL, found, fix)


def exit_status(checks: Iterable[Check]) -> int:
    """0 every check ok, 1 any warn, 2 any fail."""
    return int(max((c.status for c in checks), default=Status.OK))


def to_json(checks: list[Check], duration_s: float) -> str:
    return json.dumps({"status": Status(exit_status(checks)).label, "exit_status": exit_status(checks),
                       "duration_s": round(duration_s, 3), "checks": [c.as_dict() for c in checks]}, indent=2)


def to_text(checks: list[Check], duration_s: float) -> str:
    counts = {s: sum(c.status == s for c in checks) for s in Status}
    summary = (f"{counts[Status.OK]} ok, {counts[Status.WARN]} warn, {counts[Status.FAIL]} fail "
               f"in {duration_s:.1f} s")
    return "\n".join([*(c.line() for c in checks), summary])
