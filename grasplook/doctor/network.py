"""The network edge's checks: a control token for listeners beyond loopback, the TLS certificate
(names the host headsets use, not expired, matches its key), the allowed browser origins.

Only the standard library's ``ssl`` reads the certificate: these checks also run inside the
daemon's process at ``serve`` start, which imports no other crypto stack.
"""

from __future__ import annotations

import ipaddress
import ssl
import time
from urllib.parse import urlsplit

from grasplook.config import Settings
from grasplook.config import _is_loopback as is_loopback  # the rule the config's own token check uses
from grasplook.doctor.result import Check, fail, ok, warn

EXPIRY_WARN_DAYS = 14
MIN_TOKEN_CHARS = 16
WILDCARD_HOSTS = ("0.0.0.0", "::", "")


def listeners(s: Settings) -> list[tuple[str, str]]:
    return [("twin", s.twin.host), ("haptic udp", s.haptic.udp_host), ("haptic tcp", s.haptic.tcp_host)]


def token_check(s: Settings) -> Check:
    name = "net.token"
    beyond = [f"{what} {host}" for what, host in listeners(s) if not is_loopback(host)]
    if not beyond:
        return ok(name, "every listener on loopback" + ("; control token set" if s.security.control_token else ""))
    token = s.security.control_token
    if not token:  # the config refuses this already; kept for settings built in code
        return fail(name, f"{', '.join(beyond)} beyond loopback without a control token",
                    "set GRASPLOOK_SECURITY__CONTROL_TOKEN (serve refuses to start without it)")
    haptic_open = not s.haptic.allowed_sources and any(
        not is_loopback(host) for host in (s.haptic.udp_host, s.haptic.tcp_host))
    if haptic_open:
        return warn(name, "haptic endpoints beyond loopback accept packets from any address",
                    "list the sender's address in [haptic] allowed_sources")
    if len(token) < MIN_TOKEN_CHARS:
        return warn(name, f"control token of {len(token)} characters for {', '.join(beyond)}",
                    f"use at least {MIN_TOKEN_CHARS} random characters (python -c 'import secrets; "
                    "print(secrets.token_urlsafe())')")
    return ok(name, f"control token set for {', '.join(beyond)}")


def headset_hosts(s: Settings) -> list[str]:
    """The names headsets will use for the twin: its bind address, and every https:// origin's host."""
    hosts = [] if s.twin.host in WILDCARD_HOSTS or is_loopback(s.twin.host) else [s.twin.host]
    for origin in s.twin.allowed_origins:
        parts = urlsplit(origin)
        if parts.scheme == "https" and parts.hostname and parts.hostname not in hosts:
            hosts.append(parts.hostname)
    return hosts


def _decode_cert(path: str) -> dict:
    return ssl._ssl._test_decode_cert(path)  # type: ignore[attr-defined]  # the stdlib's PEM reader


def san_covers(san: list[tuple[str, str]], host: str) -> bool:
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        address = None
    for kind, value in san:
        if address is not None and kind == "IP Address":
            try:
                if ipaddress.ip_address(value.strip()) == address:
                    return True
            except ValueError:
                continue
        elif address is None and kind == "DNS":
            value = value.lower()
            if value == host.lower():
                return True
            if value.startswith("*.") and host.lower().partition(".")[2] == value[2:]:
                return True
    return False


def tls_check(s: Settings, now_s: float | None = None) -> Check:
    name = "net.tls"
    if not s.twin.tls:
        if is_loopback(s.twin.host):
            return ok(name, "plain http/ws on loopback")
        return warn(name, f"plain http/ws on {s.twin.host}: a headset's WebXR needs https",
                    f"grasplook tls make-cert --host {s.twin.host if s.twin.host not in WILDCARD_HOSTS else 'HOST'} "
                    "--out certs, then [twin] tls_cert / tls_key (docs/xr.md)")
    try:
        cert = _decode_cert(s.twin.tls_cert)
    except (ssl.SSLError, OSError, AttributeError) as exc:
        return fail(name, f"cannot read {s.twin.tls_cert}: {exc}", "point [twin] tls_cert at a PEM certificate")
    try:
        ssl.create_default_context(ssl.Purpose.CLIENT_AUTH).load_cert_chain(s.twin.tls_cert, s.twin.tls_key)
    except (ssl.SSLError, OSError) as exc:
        return fail(name, f"{s.twin.tls_key} does not load with {s.twin.tls_cert}: {exc}",
                    "use the key made with the certificate (grasplook tls make-cert writes both)")
    now = time.time() if now_s is None else now_s
    not_after = ssl.cert_time_to_seconds(cert["notAfter"])
    not_before = ssl.cert_time_to_seconds(cert["notBefore"])
    remake = f"grasplook tls make-cert --host {' --host '.join(headset_hosts(s)) or 'HOST'} --out certs"
    if now >= not_after:
        return fail(name, f"certificate expired on {cert['notAfter']}", remake)
    if now < not_before:
        return fail(name, f"certificate not valid before {cert['notBefore']} (is the clock right?)",
                    "check the clock (pc.clock), or remake it: " + remake)
    san = list(cert.get("subjectAltName", ()))
    hosts = headset_hosts(s)
    if not hosts:
        return warn(name, "cannot tell which address headsets use (twin binds "
                          f"{s.twin.host!r}, no https:// origin)",
                    f"add https://HOST:{s.twin.port} to [twin] allowed_origins, HOST as the headset types it")
    missing = [h for h in hosts if not san_covers(san, h)]
    names = ", ".join(v for _, v in san) or "nothing"
    if missing:
        return fail(name, f"certificate names {names}, not {', '.join(missing)}", remake)
    days = (not_after - now) / 86400.0
    if days < EXPIRY_WARN_DAYS:
        return warn(name, f"certificate for {', '.join(hosts)} expires in {days:.0f} days", remake)
    return ok(name, f"certificate names {', '.join(hosts)}, valid {days:.0f} more days")


def origins_check(s: Settings) -> Check:
    name = "net.origins"
    bad = []
    for origin in s.twin.allowed_origins:
        parts = urlsplit(origin)
        if parts.scheme not in ("http", "https") or not parts.hostname or parts.path or parts.query:
            bad.append(origin)
    if bad:
        return fail(name, f"not origins: {', '.join(map(repr, bad))}",
                    "write each as scheme://host[:port], e.g. https://192.168.1.20:8765 (no path, no wildcard)")
    if s.twin.tls and not any(o.startswith("https://") for o in s.twin.allowed_origins):
        return warn(name, "TLS on, but no https:// origin allowed",
                    f"add https://HOST:{s.twin.port} for pages served from elsewhere (the twin's own page is "
                    "always allowed)")
    return ok(name, f"{len(s.twin.allowed_origins)} allowed: {', '.join(s.twin.allowed_origins)}")


def check_network(s: Settings, now_s: float | None = None) -> list[Check]:
    return [token_check(s), tls_check(s, now_s), origins_check(s)]
