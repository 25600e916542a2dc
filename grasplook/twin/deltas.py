"""Compact twin streams: full states in, rounded deltas out, and back (no sockets, no clocks).

The server keeps one :class:`DeltaEncoder` per compact connection and feeds it the full `state`
(the JSON form, objects included) it would have sent; the encoder returns the messages to send:

- ``objects`` — when a track appears, moves more than ``ObjectThresholds.position_m``, changes
  class, changes score by ``score`` or more, is detected again (its age restarts), turns visible
  or stale, or leaves (its id in ``removed``); and every ``full_interval_s`` all of them with
  ``full: true`` (the client replaces its table). An object's ``age`` is its age at the message's
  ``t``; a client adds the time since (``state.t - objects.t``).
- ``state`` — ``type``, ``seq``, ``t`` and the fields that differ from the previous state sent on
  this connection (nested maps: only the changed fields inside; a field that disappeared: null),
  and every ``full_interval_s`` all fields with ``full: true``. No ``objects`` field.

Numbers are rounded here, once, to what the robot and the detector give (:data:`ROUNDING`): a
reading that moved less than that is unchanged and not sent. Deltas are relative to what *this
connection* was sent, so a state the server drops for a slow client (newest wins) loses nothing.

:class:`DeltaDecoder` is the client's half: compact messages in, the JSON form of each state out
(the browser viewer, grasplook/web/twin_codec.js, and the Unity kit do the same).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

#: Decimal places per field name inside state and objects messages: q and rotations 1e-4 rad,
#: positions 0.1 mm, forces 0.01 N. Lists are rounded element-wise.
ROUNDING: dict[str, int] = {
    "q": 4, "tcp": 4, "target": 4, "gripper": 4, "following_error_m": 4,
    "haptic_n": 2, "base_n": 2, "gripper_n": 2,
    "position": 4, "distance_bbox": 4, "distance_mask": 4, "score": 3, "age": 3,
}


@dataclass(frozen=True)
class ObjectThresholds:
    position_m: float = 0.002   # a track that moved less is not re-sent
    score: float = 0.05
    age_s: float = 0.1          # re-detected: its detection time moved by more than this


def round_fields(part: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``part`` with the :data:`ROUNDING` fields rounded, nested maps included."""
    out: dict[str, Any] = {}
    for key, value in part.items():
        places = ROUNDING.get(key)
        if isinstance(value, dict):
            out[key] = round_fields(value)
        elif places is None or value is None or isinstance(value, bool):
            out[key] = value
        elif isinstance(value, (list, tuple)):
            out[key] = [round(float(v), places) for v in value]
        else:
            out[key] = round(float(value), places)
    return out


def whole_state(state: dict[str, Any]) -> dict[str, Any]:
    """A state as one self-contained compact message: every field rounded, objects inside, ``full``
    set. For transports that lose messages (the WebRTC `twin` channel), where a delta's base may
    never have arrived; a :class:`DeltaDecoder` or any compact decoder reads it alone."""
    objects = [round_fields(record) for record in state.get("objects") or []]
    body = round_fields({k: v for k, v in state.items() if k not in ("type", "seq", "t", "objects")})
    return {"type": "state", "seq": state.get("seq", 0), "t": float(state.get("t") or 0.0), "full": True,
            **body, "objects": objects}


def _diff(new: dict[str, Any], old: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in new.items():
        if key not in old:
            out[key] = value
        elif isinstance(value, dict) and isinstance(old[key], dict):
            inner = _diff(value, old[key])
            if inner:
                out[key] = inner
        elif value != old[key]:
            out[key] = value
    for key in old:
        if key not in new:
            out[key] = None
    return out


def _merge(into: dict[str, Any], delta: dict[str, Any]) -> None:
    for key, value in delta.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


class DeltaEncoder:
    """One connection's compact stream. ``messages(state)`` -> the messages to send, in order."""

    def __init__(self, full_interval_s: float = 1.0, thresholds: ObjectThresholds = ObjectThresholds()) -> None:
        self.full_interval_s = full_interval_s
        self.thresholds = thresholds
        self._state: dict[str, Any] | None = None      # the rounded state last sent, objects left out
        self._objects: dict[int, dict[str, Any]] = {}  # id -> rounded record as last sent
        self._detected_t: dict[int, float] = {}        # id -> t - age of the record last sent
        self._full_t = -math.inf

    def messages(self, state: dict[str, Any]) -> list[dict[str, Any]]:
        t = float(state.get("t") or 0.0)
        full = t - self._full_t >= self.full_interval_s or self._state is None
        if full:
            self._full_t = t
        out = []
        objects = self._objects_message(t, state.get("objects") or [], full)
        if objects is not None:
            out.append(objects)
        body = round_fields({k: v for k, v in state.items() if k not in ("type", "seq", "t", "objects")})
        head = {"type": "state", "seq": state.get("seq", 0), "t": t}
        if full or self._state is None:
            out.append({**head, "full": True, **body})
        else:
            out.append({**head, **_diff(body, self._state)})
        self._state = body
        return out

    def _objects_message(self, t: float, objects: list[dict[str, Any]], full: bool) -> dict[str, Any] | None:
        current = {}
        changed = []
        for obj in objects:
            record = round_fields(obj)
            key = record["id"]
            current[key] = record
            if full or self._changed(t, record):
                changed.append(record)
                self._objects[key] = record
                self._detected_t[key] = t - float(record.get("age") or 0.0)
        removed = [key for key in self._objects if key not in current]
        for key in removed:
            del self._objects[key]
            del self._detected_t[key]
        if full:
            return {"type": "objects", "t": t, "full": True, "objects": changed}
        if not changed and not removed:
            return None
        return {"type": "objects", "t": t, "objects": changed, "removed": removed}

    def _changed(self, t: float, record: dict[str, Any]) -> bool:
        sent = self._objects.get(record["id"])
        if sent is None:
            return True
        th = self.thresholds
        if (record["class"] != sent["class"] or record["visible"] != sent["visible"]
                or record["stale"] != sent["stale"] or abs(record["score"] - sent["score"]) >= th.score
                or math.dist(record["position"], sent["position"]) > th.position_m):
            return True
        for key in ("distance_bbox", "distance_mask"):
            a, b = record.get(key), sent.get(key)
            if (a is None) != (b is None) or (a is not None and abs(a - b) > th.position_m):
                return True
        return abs((t - float(record["age"])) - self._detected_t[record["id"]]) > th.age_s


class DeltaDecoder:
    """The client's half: ``apply(message)`` -> the JSON form of a `state` (objects included),
    or None for any other message (an ``objects`` message updates the table the next state shows)."""

    def __init__(self) -> None:
        self.state: dict[str, Any] | None = None
        self._objects: dict[Any, tuple[dict[str, Any], float]] = {}  # id -> (record, its message's t)
        self.objects_messages = 0

    def apply(self, message: dict[str, Any]) -> dict[str, Any] | None:
        kind = message.get("type")
        if kind == "objects":
            self.objects_messages += 1
            t = float(message.get("t", 0.0))
            if message.get("full"):
                self._objects.clear()
            for record in message.get("objects") or []:
                self._objects[record.get("id")] = (record, t)
            for key in message.get("removed") or []:
                self._objects.pop(key, None)
            return None
        if kind != "state":
            return None
        if "objects" in message:  # a whole state (whole_state): its own objects, the table replaced
            t = float(message.get("t", 0.0))
            self._objects = {record.get("id"): (record, t) for record in message.get("objects") or []}
        delta = {k: v for k, v in message.items() if k not in ("full", "objects")}
        if message.get("full") or self.state is None:
            self.state = delta
        else:
            _merge(self.state, delta)
        view = copy.deepcopy(self.state)  # the caller may keep or change it; our copy stays ours
        t = float(view.get("t", 0.0))
        view["objects"] = [
            {**copy.deepcopy(record), "age": round(float(record.get("age", 0.0)) + max(0.0, t - sent_t), 4)}
            for record, sent_t in sorted(self._objects.values(), key=lambda item: _sort_key(item[0].get("id")))]
        return view


def _sort_key(value: Any) -> tuple[int, Any]:
    return (0, value) if isinstance(value, (int, float)) else (1, str(value))
