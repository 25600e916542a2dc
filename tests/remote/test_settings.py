"""`[remote]`: only with a control token and TLS, or the server and the gateway refuse to start (exit 2)."""

import subprocess
import sys

import pytest

from grasplook.config import load_settings
from grasplook.errors import ConfigError
from grasplook.twin.tls import make_cert


def test_enabled_needs_a_token_and_tls(tmp_path):
    with pytest.raises(ConfigError, match="remote.enabled needs security.control_token"):
        load_settings(environ={"GRASPLOOK_REMOTE__ENABLED": "true", "GRASPLOOK_SECURITY__CONTROL_TOKEN": "t"})
    cert, key = make_cert(["127.0.0.1"], tmp_path)
    tls = {"GRASPLOOK_TWIN__TLS_CERT": str(cert), "GRASPLOOK_TWIN__TLS_KEY": str(key)}
    with pytest.raises(ConfigError, match="remote.enabled needs"):
        load_settings(environ={"GRASPLOOK_REMOTE__ENABLED": "true", **tls})
    settings = load_settings(environ={"GRASPLOOK_REMOTE__ENABLED": "true", "GRASPLOOK_SECURITY__CONTROL_TOKEN": "t",
                                      **tls})
    assert settings.remote.enabled


def test_ice_server_urls_are_checked():
    with pytest.raises(ConfigError, match="starts with stun:, turn: or turns:"):
        load_settings(environ={"GRASPLOOK_REMOTE__ICE_SERVERS": '[{urls = ["http://x"]}]'})
    server = '[{urls = ["turn:10.0.0.1:3478"], username = "u", credential = "hidden-secret"}]'
    settings = load_settings(environ={"GRASPLOOK_REMOTE__ICE_SERVERS": server})
    assert settings.remote.ice_servers[0].username == "u"
    assert "hidden-secret" not in repr(settings.remote.ice_servers[0])


def test_the_gateway_refuses_to_start_without_token_and_tls():
    result = subprocess.run([sys.executable, "-m", "grasplook", "remote", "gateway"], capture_output=True, text=True,
                            timeout=60, env={"PATH": "/usr/bin:/bin"})
    assert result.returncode == 2
    assert "needs security.control_token and [twin] tls_cert" in result.stderr
