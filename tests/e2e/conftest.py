"""The `daemon` fixture of the end-to-end tests: `serve --mock` as a subprocess on ephemeral
ports (tests/e2e/daemon.py), killed if a test left it running. Modules that need other
settings define their own."""

import pytest

from tests.e2e.daemon import start_daemon


@pytest.fixture
def daemon(tmp_path):
    d = start_daemon(tmp_path)
    yield d
    if d.process.poll() is None:
        d.process.kill()
        d.process.wait()
