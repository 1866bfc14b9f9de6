"""Put :func:`kagami.console.gate.decide` in front of viser's web server.

viser 1.1 offers no hook for requests: its ``WebsockServer.start()`` calls
``websockets.asyncio.server.serve(..., process_request=<its file server>)``. :func:`gated_server`
wraps that one call, while the ``ViserServer`` is constructed (its constructor returns only once
the server listens), so that every HTTP request and WebSocket handshake meets the gate first;
``websockets.serve`` is restored right after. Refusals are counted and logged by the caller's
``on_refusal``. :func:`remote_address` reads a browser's address from viser's live connections.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import viser
import websockets.asyncio.server as ws_server
from websockets.datastructures import Headers
from websockets.http11 import Response

from .gate import Policy, Refusal, decide

_PATCH = threading.Lock()


def _response(r: Refusal) -> Response:
    headers = Headers(list(r.headers))
    headers["Content-Length"] = str(len(r.body))
    return Response(r.status, r.reason, headers, r.body)


@contextmanager
def _gate_serve(policy: Policy, on_refusal: Callable[[str, Refusal], None]) -> Iterator[None]:
    original = ws_server.serve

    def serve(handler, *args, process_request=None, **kw):  # noqa: ANN001, ANN002, ANN003, ANN202 - websockets' signature
        def gated(connection, request):  # noqa: ANN001, ANN202
            headers = {k.lower(): v for k, v in request.headers.raw_items()}
            websocket = headers.get("upgrade", "").lower() == "websocket"
            refusal = decide(policy, request.path, headers, websocket)
            if refusal is not None:
                if refusal.status >= 400:
                    on_refusal(str(connection.remote_address[0]) if connection.remote_address else "?", refusal)
                return _response(refusal)
            return process_request(connection, request) if process_request is not None else None

        return original(handler, *args, process_request=gated, **kw)

    with _PATCH:
        ws_server.serve = serve
        try:
            yield
        finally:
            ws_server.serve = original


def gated_server(policy: Policy, on_refusal: Callable[[str, Refusal], None], **kw: object) -> viser.ViserServer:
    """A ``viser.ViserServer(**kw)`` whose every request passes :func:`decide` first."""
    with _gate_serve(policy, on_refusal):
        return viser.ViserServer(**kw)  # type: ignore[arg-type]


def remote_address(server: viser.ViserServer, client_id: int) -> str:
    """The browser's IP address as viser's connection saw it ("?" when gone)."""
    connection = getattr(getattr(server, "_websock_server", None), "_live_connections", {}).get(client_id)
    address = getattr(connection, "remote_address", None)
    return str(address[0]) if address else "?"
