"""Install the project and its extras into a virtual environment, with uv where it can be had.

    python scripts/install_venv.py VENV_PYTHON 'REQUIREMENT' [...]

`make venv` runs it with .venv's interpreter. uv unpacks and byte-compiles in parallel: on
this project's 2-vCPU machines a fresh install took 35 s against pip's 98 s (torch and
torchvision are 5.6 GB unpacked; docs/benchmarks.md, "Install and the test suite"). It
resolves the same versions as pip: pip's own configuration (`pip config list`, its files and
PIP_* variables: local wheel folders, extra indexes, constraints, the CA bundle), which uv does
not read, is passed to it as options, and `--index-strategy unsafe-best-match` picks the best
version over every index as pip does. uv's cache sits inside the venv (same file system, so the
venv's files are hard links to it, not copies: no second 5.6 GB), and goes with it.

Where uv cannot be installed or fails, pip installs as before, after saying why. GRASPLOOK_PIP=1
asks for pip outright.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

UV = "uv==0.13.15"
# pip's option -> uv's option taking the same values (each space-separated value passed on its own)
PIP_TO_UV = {"index-url": "--index-url", "extra-index-url": "--extra-index-url",
             "find-links": "--find-links", "constraint": "--constraint"}


def pip_settings(python: str) -> dict[str, list[str]]:
    """pip's effective settings, from its files and PIP_* variables."""
    try:
        listing = subprocess.run([python, "-m", "pip", "config", "list"], capture_output=True, text=True,
                                 check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return {}
    return parse_pip_config(listing)


def parse_pip_config(listing: str) -> dict[str, list[str]]:
    """`pip config list`'s lines (``scope.key='value'``, ``:env:.key='value'``) as key -> values."""
    settings: dict[str, list[str]] = {}
    for line in listing.splitlines():
        name, sep, value = line.partition("=")
        if not sep or "." not in name:
            continue
        key = name.rsplit(".", 1)[1]
        settings.setdefault(key, []).extend(value.strip().strip("'\"").split())
    return settings


def uv_options(settings: dict[str, list[str]]) -> list[str]:
    options = ["--index-strategy", "unsafe-best-match"]
    for key, flag in PIP_TO_UV.items():
        for value in dict.fromkeys(settings.get(key, [])):  # env and files may name the same one
            options += [flag, value]
    if settings.get("no-index", ["false"])[-1].lower() in ("1", "true", "yes", "on"):
        options.append("--no-index")
    return options


def venv_of(python: str) -> Path:
    """The venv a `VENV/bin/python` belongs to: not resolve(), the venv's python links out of it."""
    return Path(python).absolute().parents[1]


def install_with_uv(python: str, requirements: list[str]) -> bool:
    venv = venv_of(python)
    uv = venv / "bin" / "uv"
    if not uv.exists():
        fetched = subprocess.run([python, "-m", "pip", "install", "--quiet", UV])
        if fetched.returncode != 0 or not uv.exists():
            print(f"install_venv: could not install {UV}; installing with pip instead", file=sys.stderr)
            return False
    settings = pip_settings(python)
    env = {**os.environ, "UV_CACHE_DIR": str(venv / ".uv-cache")}
    if settings.get("cert") and "SSL_CERT_FILE" not in env:
        env["SSL_CERT_FILE"] = settings["cert"][-1]
    command = [str(uv), "pip", "install", "--quiet", "--python", python, "--compile-bytecode",
               *uv_options(settings), *requirements]
    if subprocess.run(command, env=env).returncode != 0:
        print("install_venv: uv failed (above); installing with pip instead", file=sys.stderr)
        return False
    return True


def install_with_pip(python: str, requirements: list[str]) -> None:
    subprocess.run([python, "-m", "pip", "install", "--quiet", "--upgrade", "pip"], check=True)
    subprocess.run([python, "-m", "pip", "install", "--quiet", *requirements], check=True)


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    python, requirements = argv[0], argv[1:]
    started = time.monotonic()
    tool = "pip"
    if os.environ.get("GRASPLOOK_PIP") != "1" and install_with_uv(python, requirements):
        tool = "uv"
    else:
        try:
            install_with_pip(python, requirements)
        except subprocess.CalledProcessError as exc:
            return exc.returncode or 1
    print(f"install_venv: {' '.join(requirements)} installed with {tool} in {time.monotonic() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
