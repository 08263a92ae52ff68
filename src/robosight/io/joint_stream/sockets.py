"""Small socket helpers shared by the joint stream's server and receiver; each is best effort and never raises."""

from __future__ import annotations

import socket
from typing import Any

from robosight.io.joint_stream.protocol import MAX_TOKEN_LINE_BYTES, error_line


def enable_keepalive(sock: socket.socket) -> None:
    """Turn on TCP keep-alive probes (after 10 s idle, every 5 s, 3 tries) where the platform has them."""
    # A peer that vanished without a FIN (cable, crash, NAT) is otherwise never noticed on an idle stream.
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
        for name, value in (("TCP_KEEPIDLE", 10), ("TCP_KEEPINTVL", 5), ("TCP_KEEPCNT", 3)):
            if hasattr(socket, name):
                sock.setsockopt(socket.IPPROTO_TCP, getattr(socket, name), value)
    except OSError:
        pass


def tell_reason(sock: socket.socket, reason: str) -> None:
    """Send ``{"error": reason}`` and a FIN, best effort and never blocking (a full socket just misses it),
    so a refused client learns why. Only for sockets no other thread writes to, so the line cannot land
    inside a half-sent message."""
    try:
        sock.setblocking(False)
        sock.send(error_line(reason))
        sock.shutdown(socket.SHUT_WR)
        # Read what it already sent (a token line): closing with unread data would send a reset, which may
        # reach the client before it has read the error line.
        sock.recv(MAX_TOKEN_LINE_BYTES)
    except OSError:
        pass


def close_quietly(sock: socket.socket) -> None:
    """Close ``sock``, ignoring the errors of a socket that is already gone."""
    try:
        sock.close()
    except OSError:
        pass


def peer_name(addr: Any) -> str:
    """``host:port`` of a peer address, for log lines; ``str(addr)`` for anything else."""
    try:
        return f"{addr[0]}:{addr[1]}"
    except (TypeError, IndexError):
        return str(addr)
