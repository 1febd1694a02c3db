"""Every key binding of the workbench is a key name the terminal can really produce.

Textual turns what the terminal sends (a character, an escape sequence) into a key name
(``]`` becomes ``right_square_bracket``); a binding spelled any other way never fires.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import shutil

from textual import events
from textual._ansi_sequences import ANSI_SEQUENCES_KEYS
from textual._xterm_parser import XTermParser
from textual.binding import Binding

import workbench.tui
from hecg.records.session import read_session
from tests.workbench.tui_helpers import EXAMPLE, SIZE, replay_app, run, settle
from workbench.jumps import jump_targets


def _terminal_keys(data: str) -> list[events.Key]:
    """The key events Textual's terminal parser makes of the bytes ``data``."""
    return [e for e in XTermParser().feed(data) if isinstance(e, events.Key)]


def _producible() -> set[str]:
    """Every key name the parser gives for a printable or control character or a known
    escape sequence."""
    names: set[str] = set()
    for seq in [*ANSI_SEQUENCES_KEYS, *map(chr, range(1, 127))]:
        names.update(k.key for k in _terminal_keys(seq))
    return names


def _bindings():
    """(owner, key) for every binding of every class under workbench.tui."""
    for info in pkgutil.walk_packages(workbench.tui.__path__, "workbench.tui."):
        mod = importlib.import_module(info.name)
        for name, cls in inspect.getmembers(mod, inspect.isclass):
            if cls.__module__ != mod.__name__:
                continue
            for b in cls.__dict__.get("BINDINGS", []):
                keys = b.key if isinstance(b, Binding) else b[0]
                for key in keys.split(","):
                    yield f"{mod.__name__}.{name}", key.strip()


def test_every_binding_is_a_key_the_terminal_sends():
    real = _producible()
    found = list(_bindings())
    owners = {o for o, _ in found}
    assert "workbench.tui.screens.replay.ReplayScreen" in owners
    assert "workbench.tui.screens.escalation.EscalationScreen" in owners
    wrong = [(o, k) for o, k in found if k not in real]
    assert not wrong, f"bindings no terminal key produces: {wrong}"


def test_brackets_as_the_terminal_sends_them_jump(tmp_path):
    """``]`` and ``[`` typed on the terminal: the parser's events, sent to the app."""
    path = tmp_path / EXAMPLE.name
    shutil.copy(EXAMPLE, path)
    want = jump_targets(read_session(path), "failure")

    async def go():
        app = replay_app(path)
        async with app.run_test(size=SIZE) as pilot:
            scr = app.screen
            for key in _terminal_keys("1"):           # the failure mark
                app._driver.send_message(key)
            await settle(pilot)
            assert scr.driver.position == want[0]
            for key in _terminal_keys("]"):
                app._driver.send_message(key)
            await settle(pilot)
            assert scr.driver.position == want[1]
            for key in _terminal_keys("["):
                app._driver.send_message(key)
            await settle(pilot)
            assert scr.driver.position == want[0]

    run(go())
