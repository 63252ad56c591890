"""meshcat's server for ``motionspec show --live``, listening on the loopback interface only.

meshcat's own ``meshcat.servers.zmqserver`` binds its ZMQ socket to 127.0.0.1 but its web
server to every interface; :class:`LoopbackBridge` is the same bridge with the web server
on 127.0.0.1. Run as ``python -m motionspec.show.live [PORT]``: prints ``zmq_url=...`` and
``web_url=...`` (or ``error=...``) and serves until terminated.
"""

from __future__ import annotations

import sys

import tornado.web
from meshcat.servers import zmqserver

HOST = "127.0.0.1"


class _LoopbackApp(tornado.web.Application):
    def listen(self, port: int, address: str = "", **kwargs: object) -> object:
        return super().listen(port, address=HOST, **kwargs)


class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
    """meshcat's ZMQ-to-websocket bridge, its web server on 127.0.0.1 only."""

    def make_app(self) -> tornado.web.Application:
        return _LoopbackApp([
            (r"/static/(.*)", zmqserver.StaticFileHandlerNoCache,
             {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
            (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
        ])


def main(argv: list[str]) -> int:
    """Serve until terminated; exit 2 (after ``error=...``) when the port cannot be bound."""
    port = int(argv[0]) if argv and argv[0] else None
    try:
        bridge = LoopbackBridge(host=HOST, port=port)
    except OSError as exc:
        print(f"error={exc.strerror or exc}", flush=True)
        return 2
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    bridge.run()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
