"""ZeroMQ endpoints: loopback unless asked otherwise, and a broken one named in one line."""

from __future__ import annotations

import re

from hneuro.io.errors import ConfigError

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]", "::1")
_TCP = re.compile(r"^tcp://(?P<host>\[[^\]]+\]|[^:/]+):(?P<port>\*|\d+)$")


def check_endpoint(endpoint: str, *, option: str, allow_remote: bool) -> str:
    """``endpoint`` if it is a ZeroMQ TCP endpoint (``tcp://HOST:PORT``; ``*`` as the port
    binds any free one) on loopback, or anywhere with ``allow_remote``; ``ipc://PATH`` (a
    local socket file) always. Else :class:`ConfigError` naming ``option``."""
    if endpoint.startswith("ipc://") and len(endpoint) > len("ipc://"):
        return endpoint
    m = _TCP.match(endpoint)
    if m is None:
        raise ConfigError(None, option, f"{endpoint!r} is not an endpoint: give tcp://HOST:PORT "
                          "(e.g. tcp://127.0.0.1:5555) or ipc://PATH")
    port = m["port"]
    if port != "*" and not 0 < int(port) < 65536:
        raise ConfigError(None, option, f"port {port} is out of range (1…65535)")
    if m["host"] not in LOOPBACK_HOSTS and not allow_remote:
        raise ConfigError(None, option, f"{endpoint} is not loopback (127.0.0.1): the controller "
                          "is reachable only on this machine unless --allow-remote is given")
    return endpoint
