"""`grasplook tls make-cert`: a self-signed certificate for HTTPS / wss on the twin port.

WebXR needs a secure origin; a headset on the LAN reaches the daemon at an IP address over
plain HTTP, which is not one. This writes ``cert.pem`` and ``key.pem`` for ``[twin] tls_cert``
and ``tls_key``: an EC P-256 key, the certificate valid for ``--days``, its subjectAltName
holding the given host (an IP address or a DNS name), ``localhost`` and ``127.0.0.1``
(Chromium refuses a certificate without a SAN). It runs the ``openssl`` command-line tool
(OpenSSL 1.1.1 or newer, for ``-addext``), which every Linux and macOS lab PC has, so
GraspLook needs no extra Python package for it. Trusting it on a headset: docs/xr.md.
"""

from __future__ import annotations

import argparse
import ipaddress
import re
import shutil
import subprocess
from pathlib import Path

from grasplook.errors import GraspLookError, UsageError

_DNS_NAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
                       r"(?:\.[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")


class CertificateError(GraspLookError):
    """openssl is missing or failed; the message says which command and why."""


def subject_alt_names(hosts: list[str]) -> list[str]:
    """``IP:…`` / ``DNS:…`` entries for ``hosts`` plus localhost and 127.0.0.1, without repeats.
    Raises UsageError for something that is neither an IP address nor a DNS name."""
    names: list[str] = []
    for host in [*hosts, "localhost", "127.0.0.1"]:
        try:
            entry = f"IP:{ipaddress.ip_address(host)}"
        except ValueError:
            if not _DNS_NAME.match(host):
                raise UsageError(f"--host: {host!r} is neither an IP address nor a DNS name") from None
            entry = f"DNS:{host.lower()}"
        if entry not in names:
            names.append(entry)
    return names


def make_cert(hosts: list[str], out_dir: Path, *, days: int = 825, openssl: str | None = None) -> tuple[Path, Path]:
    """Write ``out_dir/cert.pem`` and ``out_dir/key.pem`` (key readable by the owner only); return their paths."""
    tool = openssl or shutil.which("openssl")
    if tool is None:
        raise CertificateError("grasplook tls make-cert needs the openssl command (apt-get install openssl)")
    if not 1 <= days <= 3650:
        raise UsageError(f"--days: {days} is not within 1…3650")
    san = ",".join(subject_alt_names(hosts))
    out_dir.mkdir(parents=True, exist_ok=True)
    cert, key = out_dir / "cert.pem", out_dir / "key.pem"
    command = [tool, "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
               "-sha256", "-days", str(days), "-keyout", str(key), "-out", str(cert),
               "-subj", f"/CN={hosts[0]}/O=GraspLook self-signed", "-addext", f"subjectAltName={san}",
               "-addext", "basicConstraints=critical,CA:TRUE,pathlen:0",
               "-addext", "keyUsage=critical,digitalSignature,keyCertSign",
               "-addext", "extendedKeyUsage=serverAuth"]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=60, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise CertificateError(f"{tool} req failed: {exc}") from None
    if result.returncode != 0:
        raise CertificateError(f"{tool} req failed (exit {result.returncode}): {result.stderr.strip()[-500:]}")
    key.chmod(0o600)
    return cert, key


def add_commands(subparsers) -> None:
    tls = subparsers.add_parser("tls", help="certificates for HTTPS / wss on the twin port (WebXR, docs/xr.md)")
    commands = tls.add_subparsers(dest="tls_command", metavar="COMMAND", parser_class=type(tls))
    parser = commands.add_parser(
        "make-cert", help="write a self-signed certificate and key for [twin] tls_cert / tls_key",
        description="Write DIR/cert.pem and DIR/key.pem: a self-signed certificate whose subjectAltName holds "
                    "each --host, localhost and 127.0.0.1 (uses the openssl command).")
    parser.add_argument("--host", action="append", required=True,
                        help="the address the headset uses (IP or DNS name); repeat for more")
    parser.add_argument("--out", type=Path, required=True, help="folder for cert.pem and key.pem")
    parser.add_argument("--days", type=int, default=825, help="validity in days (default 825, Apple's limit)")
    parser.set_defaults(func=_make_cert)
    tls.set_defaults(func=lambda args: tls.print_help() or 2)


def _make_cert(args: argparse.Namespace) -> int:
    cert, key = make_cert(args.host, args.out, days=args.days)
    print(f"wrote {cert} and {key}\n"
          f"  [twin] tls_cert = \"{cert}\"\n  [twin] tls_key = \"{key}\"\n"
          f"  then open https://{args.host[0]}:8765/?mode=xr on the headset (trust the certificate first: docs/xr.md)")
    return 0
