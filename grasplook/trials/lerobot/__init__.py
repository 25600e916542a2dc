"""Recorded sessions as LeRobot v3.0 datasets (``grasplook export lerobot``; docs/datasets.md).

The modules, in the order the export uses them::

    streams.py    pass 1: a session's streams as sorted arrays (video: capture times only)
    episodes.py   where episodes begin and end (trials, engagements, the session)
    resample.py   the fps grid, at-or-before / nearest sampling, gaps (pure numpy)
    plan.py       one span → the rows of its episode(s), gaps refused or split
    writer.py     pass 2: data rows, the JPEGs each row shows into video.py, per-episode stats
    video.py      one camera's mp4 files (PyAV)
    stats.py      per-feature and per-episode statistics, aggregated as lerobot does
    layout.py     file paths, info.json, tasks / episodes / data parquet
    features.py   column names, dtypes, shapes, units
    export.py     the whole export: temp directory, rename when complete
    cli.py, hub.py, errors.py
"""
