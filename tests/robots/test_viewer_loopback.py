"""With the 3D view open, every socket the workbench listens on is on the loopback interface.

meshcat 0.3.2's own server listens on every interface (``0.0.0.0`` and ``::``); the view
starts it through ``robots._meshcat_server``, which binds its web server and its ZMQ socket
to 127.0.0.1. The view is opened as the TUI opens it: the ``v`` key of ``hecg-tui --env
tabletop``, under the real Textual Pilot.
"""

from __future__ import annotations

import asyncio

import psutil

from workbench.tui.app import make_app

LOOPBACK = {"127.0.0.1", "::1"}


def listening(proc: psutil.Process) -> list[tuple[int, str, int]]:
    """``(pid, address, port)`` of every listening inet socket of ``proc`` and its children."""
    out = []
    for p in [proc, *proc.children(recursive=True)]:
        try:
            conns = p.net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        out += [(p.pid, c.laddr.ip, c.laddr.port) for c in conns
                if c.status == psutil.CONN_LISTEN]
    return out


def test_the_3d_view_listens_on_loopback_only(tmp_path):
    app = make_app(["--env", "tabletop", "--task", "noisy_mug", "--seed", "0",
                    "--no-session", "--screenshots", str(tmp_path)])
    env = app.driver.ex.env
    seen: list[tuple[int, str, int]] = []

    async def go():
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.press("v")
            await app.workers.wait_for_complete()
            await pilot.pause()
            assert env.view is not None
            server = env.view.vis.window.server_proc.pid
            seen.extend(listening(psutil.Process()))
            assert {pid for pid, _, _ in seen} >= {server}   # its web and ZMQ sockets
            web_port = int(env.view.url.rsplit(":", 1)[1].split("/")[0])
            zmq_port = int(env.view.vis.window.zmq_url.rsplit(":", 1)[1])
            assert {web_port, zmq_port} <= {port for _, _, port in seen}

    try:
        asyncio.run(go())
    finally:
        env.close()
    assert seen, "no listening socket found while the view was open"
    exposed = [s for s in seen if s[1] not in LOOPBACK]
    assert not exposed, f"listening beyond loopback: {exposed}"
