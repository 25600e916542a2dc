"""scripts/install_venv.py: pip's configuration reaches uv, so both install the same versions
from the same places (this machine's local wheel folders and indexes, its constraints)."""

import importlib.util
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("install_venv", ROOT / "scripts" / "install_venv.py")
install_venv = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(install_venv)

LISTING = """\
:env:.cert='/etc/ssl/certs/ca-certificates.crt'
:env:.find-links='/opt/wheels'
global.constraint='/etc/xdg/pip/constraints.txt'
global.extra-index-url='file:///opt/pypi/simple file:///opt/pypi-more/simple'
global.find-links='/opt/wheels'
global.timeout='60'
not a setting line
"""


def test_pip_config_list_is_read_per_key_with_each_value():
    settings = install_venv.parse_pip_config(LISTING)
    assert settings["extra-index-url"] == ["file:///opt/pypi/simple", "file:///opt/pypi-more/simple"]
    assert settings["find-links"] == ["/opt/wheels", "/opt/wheels"]  # the variable and the file
    assert settings["cert"] == ["/etc/ssl/certs/ca-certificates.crt"]


def test_uv_gets_pips_indexes_links_and_constraints_once_each_and_picks_as_pip_does():
    options = install_venv.uv_options(install_venv.parse_pip_config(LISTING))
    pairs = list(zip(options[::2], options[1::2]))
    assert pairs[0] == ("--index-strategy", "unsafe-best-match")  # the best version over every index
    assert ("--extra-index-url", "file:///opt/pypi/simple") in pairs
    assert ("--extra-index-url", "file:///opt/pypi-more/simple") in pairs
    assert pairs.count(("--find-links", "/opt/wheels")) == 1
    assert ("--constraint", "/etc/xdg/pip/constraints.txt") in pairs
    assert not any(flag.startswith("--timeout") or flag == "--cert" for flag, _ in pairs)  # no uv equivalent passed


@pytest.mark.parametrize(("value", "expected"), [("true", True), ("1", True), ("false", False)])
def test_no_index_is_passed_on(value, expected):
    options = install_venv.uv_options(install_venv.parse_pip_config(f"global.no-index='{value}'\n"))
    assert ("--no-index" in options) is expected


def test_the_venv_is_the_one_the_python_link_is_in(tmp_path):
    real = tmp_path / "pyenv" / "bin" / "python3.11"
    real.parent.mkdir(parents=True)
    real.write_text("")
    link = tmp_path / "project" / ".venv" / "bin" / "python"
    link.parent.mkdir(parents=True)
    os.symlink(real, link)
    assert install_venv.venv_of(str(link)) == tmp_path / "project" / ".venv"
