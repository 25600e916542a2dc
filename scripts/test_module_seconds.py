#!/usr/bin/env python3
"""Each test module's seconds from a pytest JUnit XML file, for the suite's run order.

    python scripts/test_module_seconds.py artifacts/junit.xml [--out tests/module_seconds.json]

`make test` runs two workers, a module at a time each, longest first (tests/conftest.py): the
order comes from these seconds (setup, call and teardown of every test in the module, as
JUnit reports them), and modules not listed yet from a guess by their marks. Refresh the file
after a change that moves a module's time by much; a stale file only changes the order.
"""

from __future__ import annotations

import argparse
import json
import sys
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def module_path(classname: str) -> str | None:
    """`tests.io.test_x.TestY` → `tests/io/test_x.py` (the longest prefix that is a file)."""
    parts = [part for part in classname.split(".") if part]
    for end in range(len(parts), 0, -1):
        candidate = Path(*parts[:end]).with_suffix(".py")
        if (ROOT / candidate).is_file():
            return candidate.as_posix()
    return None


def module_seconds(junit: Path) -> dict[str, float]:
    seconds: dict[str, float] = defaultdict(float)
    for case in ET.parse(junit).getroot().iter("testcase"):
        path = module_path(case.get("classname", ""))
        if path is not None:
            seconds[path] += float(case.get("time", "0") or 0)
    return {path: round(s, 1) for path, s in sorted(seconds.items(), key=lambda item: -item[1])}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("junit", type=Path, help="a JUnit XML file from pytest --junitxml")
    parser.add_argument("--out", type=Path, default=None, help="write the JSON here (default: standard output)")
    args = parser.parse_args()
    try:
        seconds = module_seconds(args.junit)
    except (OSError, ET.ParseError) as exc:
        print(f"{args.junit}: {exc}", file=sys.stderr)
        return 2
    if not seconds:
        print(f"{args.junit}: no test cases with a module under {ROOT}", file=sys.stderr)
        return 2
    text = json.dumps(seconds, indent=1) + "\n"
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text)
        print(f"{len(seconds)} modules, {sum(seconds.values()):.0f} s in all -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
