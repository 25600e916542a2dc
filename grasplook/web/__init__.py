"""The browser viewer: static files served by the twin server at ``GET /``.

The twin server maps a request path to a file with :func:`resolve`::

    from grasplook.web import resolve
    found = resolve(request.path)      # "/" -> index.html; None for anything else
    if found is not None:
        body, content_type = found

Only the files listed in :data:`STATIC_FILES` are served (no directory walking, no
``..``), each with an explicit MIME type: JavaScript modules are refused by browsers
unless served as ``text/javascript``.
"""

from __future__ import annotations

from importlib import resources

#: URL path -> (file inside this package, Content-Type). "/" serves index.html.
STATIC_FILES: dict[str, tuple[str, str]] = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/viewer.css": ("viewer.css", "text/css; charset=utf-8"),
    "/app.js": ("app.js", "text/javascript; charset=utf-8"),
    "/connection.js": ("connection.js", "text/javascript; charset=utf-8"),
    "/kinematics.js": ("kinematics.js", "text/javascript; charset=utf-8"),
    "/scene.js": ("scene.js", "text/javascript; charset=utf-8"),
    "/models.js": ("models.js", "text/javascript; charset=utf-8"),
    "/xr.js": ("xr.js", "text/javascript; charset=utf-8"),
    "/vendor/three.bundle.min.js": ("vendor/three.bundle.min.js", "text/javascript; charset=utf-8"),
    "/vendor/LICENSE-three.txt": ("vendor/LICENSE-three.txt", "text/plain; charset=utf-8"),
    "/twin_codec.js": ("twin_codec.js", "text/javascript; charset=utf-8"),
    "/vendor/msgpack.bundle.min.js": ("vendor/msgpack.bundle.min.js", "text/javascript; charset=utf-8"),
    "/vendor/LICENSE-msgpack.txt": ("vendor/LICENSE-msgpack.txt", "text/plain; charset=utf-8"),
}


def resolve(path: str) -> tuple[bytes, str] | None:
    """``(body, content_type)`` for a viewer URL path, or None if it is not a viewer file.

    ``path`` may carry a query string (``/?ws=...``); it is ignored.
    """
    path = path.split("?", 1)[0].split("#", 1)[0]
    entry = STATIC_FILES.get(path)
    if entry is None:
        return None
    name, content_type = entry
    body = resources.files(__package__).joinpath(name).read_bytes()
    return body, content_type
