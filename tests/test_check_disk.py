"""scripts/check_disk.sh: the Makefile's check before the first install of .venv."""

import re
import shutil
import subprocess
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "check_disk.sh"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["sh", str(SCRIPT), *args], capture_output=True, text=True, timeout=30)


def test_passes_where_the_space_is_there(tmp_path):
    free_gb = shutil.disk_usage(tmp_path).free // 2**30
    r = run(str(max(0, free_gb - 1)), str(tmp_path))
    assert r.returncode == 0 and r.stderr == ""


def test_says_where_and_how_much_where_it_is_not(tmp_path):
    free_gb = shutil.disk_usage(tmp_path).free // 2**30
    r = run(str(free_gb + 1000), str(tmp_path))
    assert r.returncode == 1
    said = re.search(rf"needs about {free_gb + 1000} GB free on {re.escape(str(tmp_path))}'s file system; "
                     r"it has (\d+) GB", r.stderr)
    assert said and abs(int(said.group(1)) - free_gb) <= 1, r.stderr  # other writers may move it a little
    assert "INSTALL_NEEDS_GB" in r.stderr


def test_an_unreadable_folder_fails(tmp_path):
    r = run("1", str(tmp_path / "missing"))
    assert r.returncode == 1 and "cannot read the free space" in r.stderr
