"""The network edge's checks on real certificates (made here with `cryptography`): expired, wrong
host, key that is not the certificate's; a missing control token stops doctor as it stops serve."""

from __future__ import annotations

import datetime
import ipaddress
import json
import subprocess
import sys

import pytest

from grasplook.config import settings_from_dict
from grasplook.doctor import network
from grasplook.doctor.result import Status

x509 = pytest.importorskip("cryptography.x509", reason="cryptography makes the test certificates")


def make_cert(folder, names: list[str], *, days: int = 365, expired: bool = False, name: str = "cert"):
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.timezone.utc)
    start, end = (now - datetime.timedelta(days=30), now - datetime.timedelta(days=1)) if expired else \
        (now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days))
    san = []
    for host in names:
        try:
            san.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            san.append(x509.DNSName(host))
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, names[0])])
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(start).not_valid_after(end)
            .add_extension(x509.SubjectAlternativeName(san), critical=False).sign(key, hashes.SHA256()))
    cert_path, key_path = folder / f"{name}.pem", folder / f"{name}-key.pem"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    key_path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    return str(cert_path), str(key_path)


def settings(cert: str, key: str, origins=("https://lab-cell.test:8765",), host="127.0.0.1"):
    data = {"twin": {"host": host, "tls_cert": cert, "tls_key": key, "allowed_origins": list(origins)}}
    if host != "127.0.0.1":
        data["security"] = {"control_token": "a-long-enough-random-token"}
    return settings_from_dict(data)


def statuses(s) -> dict[str, str]:
    return {c.name: c.status.label for c in network.check_network(s)}


def test_good_certificate(tmp_path):
    cert, key = make_cert(tmp_path, ["lab-cell.test", "localhost", "127.0.0.1"])
    assert statuses(settings(cert, key)) == {"net.token": "ok", "net.tls": "ok", "net.origins": "ok"}
    cert, key = make_cert(tmp_path, ["192.168.1.20"], name="lan")
    assert network.tls_check(settings(cert, key, origins=(), host="192.168.1.20")).status == Status.OK


def test_expired_certificate(tmp_path):
    cert, key = make_cert(tmp_path, ["lab-cell.test"], expired=True)
    check = network.tls_check(settings(cert, key))
    assert check.status == Status.FAIL and "expired" in check.found
    assert check.fix == "grasplook tls make-cert --host lab-cell.test --out certs"
    assert statuses(settings(cert, key)) == {"net.token": "ok", "net.tls": "fail", "net.origins": "ok"}


def test_certificate_for_another_host(tmp_path):
    cert, key = make_cert(tmp_path, ["other-cell.test", "localhost"])
    check = network.tls_check(settings(cert, key))
    assert check.status == Status.FAIL
    assert check.found == "certificate names other-cell.test, localhost, not lab-cell.test"
    cert, key = make_cert(tmp_path, ["192.168.1.21"], name="lan")
    assert network.tls_check(settings(cert, key, origins=(), host="192.168.1.20")).status == Status.FAIL


def test_expiring_soon_and_wrong_key(tmp_path):
    cert, key = make_cert(tmp_path, ["lab-cell.test"], days=3)
    assert network.tls_check(settings(cert, key)).status == Status.WARN
    _, other_key = make_cert(tmp_path, ["lab-cell.test"], name="other")
    check = network.tls_check(settings(cert, other_key))
    assert check.status == Status.FAIL and "does not load" in check.found


def test_headset_host_unknown(tmp_path):
    cert, key = make_cert(tmp_path, ["lab-cell.test"])
    check = network.tls_check(settings(cert, key, origins=(), host="0.0.0.0"))
    assert check.status == Status.WARN and "allowed_origins" in check.fix


def test_token_and_origins():
    beyond = {"twin": {"host": "0.0.0.0"}, "security": {"control_token": "short"}}
    assert network.token_check(settings_from_dict(beyond)).status == Status.WARN
    beyond["security"]["control_token"] = "a-long-enough-random-token"
    assert network.token_check(settings_from_dict(beyond)).status == Status.OK
    open_haptic = {**beyond, "haptic": {"udp_host": "0.0.0.0"}}
    assert network.token_check(settings_from_dict(open_haptic)).status == Status.WARN
    bad = settings_from_dict({"twin": {"allowed_origins": ["*", "http://127.0.0.1:8765/viewer"]}})
    check = network.origins_check(bad)
    assert check.status == Status.FAIL and "'*'" in check.found and "/viewer" in check.found
    # Built in code (the config refuses it): no token beyond loopback is a fail.
    s = settings_from_dict({}).model_copy(update={"twin": settings_from_dict({}).twin.model_copy(
        update={"host": "0.0.0.0"})})
    assert network.token_check(s).status == Status.FAIL


def test_missing_token_stops_doctor_like_serve(tmp_path):
    config = tmp_path / "cell.toml"
    config.write_text('[twin]\nhost = "0.0.0.0"\n')
    env = {"PATH": "/usr/bin:/bin"}
    result = subprocess.run([sys.executable, "-m", "grasplook", "doctor", "--config", str(config), "--json"],
                            capture_output=True, text=True, timeout=60, env=env)
    assert result.returncode == 2, result.stderr
    report = json.loads(result.stdout)
    assert [(c["name"], c["status"]) for c in report["checks"]] == [("config.load", "fail")]
    assert "control_token" in report["checks"][0]["found"]
