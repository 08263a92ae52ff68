"""Who may use the live view, and small connection helpers: :func:`refusal` (token, host name and
origin checks of one request), :func:`url_host`, :func:`limit_send_buffer`, :func:`abort_connection`.
Requests are aiohttp's, read by attribute; nothing here imports aiohttp."""

from __future__ import annotations

import contextlib
import hmac
import socket
from typing import Any

from robosight.io.joint_stream import is_loopback_host


def url_host(host: str) -> str:
    """The host to put in a URL for a server bound to ``host``: wildcard binds become loopback (the
    machine itself can always reach them there), IPv6 addresses get brackets."""
    host = host.strip("[]")
    host = {"": "127.0.0.1", "0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host)
    return f"[{host}]" if ":" in host else host


def refusal(request: Any, token: str | None, websocket: bool) -> str | None:
    """Why ``request`` must be refused (403), or None.

    With a ``token``: the query's ``token`` must equal it (constant-time comparison), from any host.
    Without one (a loopback server): the Host header must name a loopback address, so a web page that
    rebinds its own DNS name to 127.0.0.1 cannot read the stream; and a WebSocket that a browser opens
    from another origin (its ``Origin`` header) is refused."""
    if token is not None:
        given = request.query.get("token", "")
        if not hmac.compare_digest(given.encode("utf-8"), token.encode("utf-8")):
            return "missing or wrong token"
        return None
    if not is_loopback_host(request.url.host or ""):
        return "this server answers only to a loopback host name"
    origin = request.headers.get("Origin")
    if websocket and origin and not same_origin(origin, request):
        return "cross-origin WebSocket refused"
    return None


def same_origin(origin: str, request: Any) -> bool:
    """Whether the ``Origin`` header names the host and port the request was sent to."""
    from yarl import URL  # aiohttp's URL type (installed with it)

    try:
        o = URL(origin)
        return (o.host, o.port) == (request.url.host, request.url.port)
    except ValueError:
        return False


def limit_send_buffer(request: Any, size: int) -> None:
    """Set the kernel send buffer of the request's socket to ``size`` bytes (where the OS allows)."""
    transport = request.transport
    sock = transport.get_extra_info("socket") if transport is not None else None
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, size)


def abort_connection(request: Any) -> None:
    """Drop the request's TCP connection at once (no closing handshake: for clients that stopped reading)."""
    transport = request.transport
    if transport is not None:
        transport.abort()
