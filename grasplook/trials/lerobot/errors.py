"""Exceptions raised by the LeRobot export (grasplook.trials.lerobot).

Hierarchy::

    TrialsError                       (grasplook.trials.errors)
    └── ExportError                   root of this package's errors: the export stopped, nothing written
        ├── OutputExistsError         --out already exists
        ├── DamagedSessionError       a session file is cut off or unreadable (--allow-truncated goes on)
        ├── MissingStreamError        a session lacks a channel the dataset needs (names it)
        ├── StreamGapError            a stream has a gap over --max-gap-ms inside an episode (says where)
        └── NoEpisodesError           nothing to export (no trials under --episodes trials, all skipped)

The export writes into a hidden temporary directory beside ``--out`` and renames it at the
end, so after any of these ``--out`` does not exist.
"""

from __future__ import annotations

from grasplook.trials.errors import TrialsError


class ExportError(TrialsError):
    """Root of every error the LeRobot export raises on purpose."""


class OutputExistsError(ExportError):
    """The output directory exists already; the export never writes into or over one."""


class DamagedSessionError(ExportError):
    """A session file ends early or is unreadable past some byte (a killed daemon)."""


class MissingStreamError(ExportError):
    """A session has no messages on a channel the dataset needs, or they lack a needed field."""


class StreamGapError(ExportError):
    """Within an episode a stream has no sample closer than the tolerance to some grid times."""


class NoEpisodesError(ExportError):
    """The sessions hold no episode of the kind asked for (or every one was skipped)."""
