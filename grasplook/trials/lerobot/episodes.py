"""Where episodes begin and end in a session: per trial, per engagement, or the whole of it.

- ``trials``: ``trial_start`` … ``trial_stop`` (outcome and attempt from the events; an
  amended ``trial_outcome`` wins). A trial without its stop (the recording was cut) is skipped.
- ``engaged``: each ``engage`` … ``disengage``; one still engaged at the end runs to the last
  robot sample.
- ``session``: the first robot sample … the last.
"""

from __future__ import annotations

import dataclasses

from grasplook.trials.lerobot.streams import SessionStreams

MODES = ("trials", "engaged", "session")
DEFAULT_TASK = "teleoperated reach and grasp"


@dataclasses.dataclass(frozen=True)
class Span:
    """One episode-to-be: ``start_s`` … ``stop_s`` on the session's clock, its task text and
    labels (trial id, outcome, attempt, participant, mode; empty strings / 0 where unknown)."""

    session: str
    start_s: float
    stop_s: float
    task: str
    trial_id: str = ""
    outcome: str = ""
    attempt: int = 0
    participant: str = ""
    mode: str = ""

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    def describe(self) -> str:
        what = f"trial {self.trial_id}" if self.trial_id else "episode"
        return f"{self.session} {what} ({self.start_s:.3f} … {self.stop_s:.3f} s)"


def engaged_intervals(streams: SessionStreams) -> list[tuple[float, float]]:
    """(engage_s, disengage_s) of every engagement; an open one ends at the last robot sample."""
    out: list[tuple[float, float]] = []
    since: float | None = None
    for t_s, event in streams.events:
        kind = event.get("event")
        if kind == "engage" and since is None:
            since = t_s
        elif kind == "disengage" and since is not None:
            out.append((since, t_s))
            since = None
    if since is not None:
        out.append((since, max(since, streams.end_s)))
    return out


def _task(override: str | None, labels: dict) -> str:
    if override:
        return override
    return str(labels.get("task") or labels.get("note") or DEFAULT_TASK)


def cut(streams: SessionStreams, mode: str, task: str | None, notes: list[str]) -> list[Span]:
    """The spans of one session, in time order; what is skipped is said in ``notes``."""
    if mode not in MODES:
        raise ValueError(f"episodes mode must be one of {MODES}, got {mode!r}")
    name = streams.name
    if mode == "session":
        return [Span(name, streams.start_s, streams.end_s, _task(task, {}))]
    if mode == "engaged":
        return [Span(name, a, b, _task(task, {})) for a, b in engaged_intervals(streams)]
    starts: dict[str, tuple[float, dict]] = {}
    stops: dict[str, tuple[float, dict]] = {}
    amended: dict[str, str] = {}
    for t_s, event in streams.events:
        kind, trial_id = event.get("event"), event.get("trial_id")
        if kind == "trial_start" and trial_id:
            starts[trial_id] = (t_s, event)
        elif kind == "trial_stop" and trial_id in starts:
            stops[trial_id] = (t_s, event)
        elif kind == "trial_outcome" and trial_id in starts and event.get("outcome"):
            amended[trial_id] = event["outcome"]
    spans = []
    for trial_id, (start_s, labels) in sorted(starts.items(), key=lambda kv: kv[1][0]):
        if trial_id not in stops:
            notes.append(f"{name}: trial {trial_id} skipped: it has no trial_stop (the recording ends "
                         f"{streams.end_s - start_s:.1f} s after its start)")
            continue
        stop_s, stop_event = stops[trial_id]
        spans.append(Span(name, start_s, stop_s, _task(task, labels), trial_id=trial_id,
                          outcome=amended.get(trial_id, str(stop_event.get("outcome", "success"))),
                          attempt=int(labels.get("attempt") or 0), participant=str(labels.get("participant", "")),
                          mode=str(labels.get("mode", ""))))
    return spans
