"""Who may talk to the ``hsc teleop`` server: a per-launch token, the Host and the Origin header.

Threat model (docs/teleop.md, "Security"): the server drives a (simulated) arm and writes files,
so a connection must prove that it comes from whoever started the server. Every HTTP request
and every websocket handshake is checked before viser sees it:

- ``Host`` must name the served address (a loopback name when serving on loopback, the
  ``--host`` name, or an IP literal when serving on all interfaces) with the bound port: a page
  of another site that re-points its DNS name at 127.0.0.1 (DNS rebinding) sends its own name
  and is refused;
- a websocket's ``Origin``, when present (browsers always send it), must be ``http://`` + that
  Host: a page of another origin open in the operator's browser cannot connect;
- the request path must start with the secret token (``http://127.0.0.1:8080/<token>/``, like
  Jupyter's): the page is only served under it and the websocket only accepted on it, so a local
  process that does not know the printed URL gets 403. The token is compared in constant time.

viser's HTTP/websocket server is a ``websockets`` server whose ``process_request`` hook serves the
page. :func:`start_guarded_server` puts :meth:`AccessGuard.process_request` in front of viser's
own hook when viser starts its server (viser is neither forked nor patched for anyone else: only
the lookup of ``serve`` from viser's server module is redirected, and only while a guarded server
starts). If viser's internals change so that the guard cannot be put in place, the server is
stopped and an error raised: it never runs unguarded.
"""

from __future__ import annotations

import contextlib
import hmac
import http
import io
import ipaddress
import secrets
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from hsc.errors import HscError

__all__ = ["LOOPBACK_HOSTS", "AccessGuard", "new_token", "start_guarded_server"]

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
WILDCARD_HOSTS = ("0.0.0.0", "::", "")


def new_token() -> str:
    """A fresh secret: 32 URL-safe characters (192 random bits)."""
    return secrets.token_urlsafe(24)


def _split_host(value: str) -> tuple[str, int | None] | None:
    """``name[:port]`` or ``[v6][:port]`` -> (lower-case name without brackets, port or None)."""
    value = value.strip().lower()
    if not value:
        return None
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None
        name, rest = value[1:end], value[end + 1:]
    else:
        name, sep, rest = value.rpartition(":")
        if not sep:
            name, rest = value, ""
        else:
            rest = ":" + rest
    if rest and not (rest.startswith(":") and rest[1:].isdigit()):
        return None
    return name, int(rest[1:]) if rest else None


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


@dataclass
class AccessGuard:
    """The checks of the module docstring for a server on ``host``.

    Args:
        host: the address served (``127.0.0.1``, ``--host ADDR``, ``0.0.0.0``).
        token: the secret (None: no token; only allowed on loopback, :meth:`__post_init__`).
        port: the bound port (set by :func:`start_guarded_server` once viser has bound it;
            until then every request is refused).
    """

    host: str
    token: str | None
    port: int | None = None
    refused: list[str] = field(default_factory=list)  # reasons of the last refusals (tests, logs)
    installed: bool = False

    def __post_init__(self) -> None:
        if self.token is None and self.host not in LOOPBACK_HOSTS:
            raise HscError(f"serving on {self.host} (not loopback) needs the access token; drop --no-token")
        if self.token is not None and (not isinstance(self.token, str) or len(self.token) < 16
                                       or not all(c.isalnum() or c in "-_" for c in self.token)):
            raise HscError("the access token must be at least 16 URL-safe characters")

    # ------------------------------------------------------------------ the checks
    def host_allowed(self, value: str | None) -> bool:
        """Whether a Host header names the served address and port."""
        if value is None or self.port is None:
            return False
        parsed = _split_host(value)
        if parsed is None:
            return False
        name, port = parsed
        if (port if port is not None else 80) != self.port:
            return False
        served = self.host.lower()
        if served in LOOPBACK_HOSTS:
            return name in LOOPBACK_HOSTS
        if served in WILDCARD_HOSTS:  # any interface: an address or localhost, never a DNS name
            return name == "localhost" or _is_ip(name)
        return name == served.strip("[]")

    def origin_allowed(self, origin: str | None, host: str) -> bool:
        """A websocket's Origin: absent (not a browser) or exactly this server's origin."""
        if origin is None:
            return True
        return origin.strip().lower() == f"http://{host.strip().lower()}"

    def page_path(self, path: str) -> str | None:
        """The path viser should serve for request ``path`` (query dropped), or None if refused."""
        path = path.partition("?")[0]
        if self.token is None:
            return path
        prefix = "/" + self.token
        if not hmac.compare_digest(path[:len(prefix)].encode(), prefix.encode()):
            return None
        rest = path[len(prefix):]
        if rest in ("", "/", "/index.html"):
            return "/"
        return None

    def check(self, path: str, headers: Any) -> str | None:
        """None if a request may pass, else the reason it is refused."""
        host = headers.get("Host")
        if not self.host_allowed(host):
            return f"Host {host!r} is not this server ({self.host}:{self.port})"
        if headers.get("Upgrade", "").lower() == "websocket" and not self.origin_allowed(headers.get("Origin"), host):
            return f"Origin {headers.get('Origin')!r} is not this server's (http://{host})"
        if self.page_path(path) is None:
            return "no or wrong access token: open the URL that hsc teleop printed"
        return None

    # ------------------------------------------------------------------ the hook
    def process_request(self, inner: Callable[..., Any] | None) -> Callable[..., Any]:
        """``websockets`` process_request: refuse (403) or hand over to viser's ``inner`` hook."""
        from websockets.http11 import Request

        def guarded(connection: Any, request: Any) -> Any:
            reason = self.check(request.path, request.headers)
            if reason is not None:
                self.refused = [*self.refused[-19:], reason]
                return connection.respond(http.HTTPStatus.FORBIDDEN, f"hsc teleop: {reason}\n")
            if inner is None:
                return None
            page = self.page_path(request.path)
            return inner(connection, Request(page or "/", request.headers))

        return guarded

    def url(self) -> str:
        """The URL to open (with the token)."""
        host = self.host if self.host not in WILDCARD_HOSTS else "127.0.0.1"
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}/" + (f"{self.token}/" if self.token else "")


# ---------------------------------------------------------------------- putting the guard in place
_start_lock = threading.Lock()
_pending: AccessGuard | None = None


class _Namespace:
    """Attribute access to ``real`` with some attributes replaced."""

    def __init__(self, real: Any, **replaced: Any) -> None:
        self._real, self._replaced = real, replaced

    def __getattr__(self, name: str) -> Any:
        if name in self._replaced:
            return self._replaced[name]
        return getattr(self._real, name)


def _install_hook() -> None:
    """Make viser's server module look ``serve`` up through :func:`_guarded_serve` (once)."""
    import websockets
    import websockets.asyncio.server
    from viser.infra import _infra

    if isinstance(_infra.websockets, _Namespace):
        return
    from hsc.teleop.ws_coalesce import coalescing_consumer

    if not hasattr(_infra, "_message_consumer"):
        raise AttributeError("viser.infra._infra has no _message_consumer")
    _infra._message_consumer = coalescing_consumer()  # slider floods coalesced (hsc.teleop.ws_coalesce)
    real_serve = websockets.asyncio.server.serve

    def _guarded_serve(*args: Any, **kwargs: Any) -> Any:
        guard = _pending
        if guard is not None:
            kwargs["process_request"] = guard.process_request(kwargs.get("process_request"))
            guard.installed = True
        return real_serve(*args, **kwargs)

    server_ns = _Namespace(websockets.asyncio.server, serve=_guarded_serve)
    _infra.websockets = _Namespace(  # type: ignore[assignment]
        websockets, asyncio=_Namespace(websockets.asyncio, server=server_ns))


def start_guarded_server(guard: AccessGuard, **viser_kwargs: Any) -> Any:
    """``viser.ViserServer(**viser_kwargs)`` with ``guard`` in front of every request.

    viser prints a banner with the server's address when it starts, whatever ``verbose`` says; that
    address has no token, so the server answers it with 403, and a user who opens it sees nothing.
    The banner is swallowed here (stdout is redirected while the server starts, under the start
    lock); ``hsc teleop`` prints its own line with the address that works (:meth:`AccessGuard.url`)."""
    global _pending
    import viser

    with _start_lock:
        try:
            _install_hook()
        except (ImportError, AttributeError) as exc:
            raise HscError(f"cannot put the access check in front of this viser version: {exc}") from exc
        guard.installed = False
        _pending = guard
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # viser's banner, with the URL without the token
                server = viser.ViserServer(host=guard.host, **viser_kwargs)
        finally:
            _pending = None
    if not guard.installed:
        server.stop()
        raise HscError("cannot put the access check in front of this viser version (its server did not start "
                       "through the hook); refusing to serve unguarded")
    guard.port = int(server.get_port())
    return server
