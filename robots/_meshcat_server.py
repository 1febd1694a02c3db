"""meshcat's server, listening on the loopback interface only.

meshcat 0.3.2 binds its ZMQ socket to ``tcp://127.0.0.1`` but starts its web server with
``app.listen(port)``, which listens on every interface (``0.0.0.0`` and ``::``): anyone who
can reach the machine could watch the scene. This launcher runs meshcat's own
``ZMQWebSocketBridge`` with the web server's ``listen`` given ``address="127.0.0.1"``.

Run as ``python -m robots._meshcat_server``: like ``python -m meshcat.servers.zmqserver``
it prints ``zmq_url=...`` and ``web_url=...`` (one line each) and serves until killed.
:func:`robots.meshcat_view.start_server` starts it and connects a visualizer to it.
"""

from __future__ import annotations

import os
import sys

from meshcat.servers.zmqserver import ZMQWebSocketBridge

LOOPBACK = "127.0.0.1"


class LoopbackBridge(ZMQWebSocketBridge):
    """meshcat's ZMQ / websocket bridge with its web server bound to 127.0.0.1."""

    def __init__(self):
        super().__init__(host=LOOPBACK)

    def make_app(self):
        app = super().make_app()
        listen = app.listen

        def listen_on_loopback(port, **kwargs):
            kwargs["address"] = LOOPBACK
            return listen(port, **kwargs)

        app.listen = listen_on_loopback
        return app


def main() -> None:
    bridge = LoopbackBridge()
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    # nothing else goes to the pipe the parent read the addresses from (a full pipe that
    # nobody reads would block the server)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, sys.stdout.fileno())
    os.close(null)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
