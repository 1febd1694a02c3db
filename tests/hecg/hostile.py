"""Hostile text for the terminal tests: markup, escape sequences, C1 controls.

Shared by the CLI tests (``tests/hecg/test_hostile_text.py``) and the workbench's
(``tests/workbench/test_tui_hostile_text.py``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from hecg.io.termtext import visible
from hecg.records.session import SessionWriter, read_session

TASK = "27_2"
#: names a plan graph or a session may hold: markup, a closing tag that crashes a markup
#: parser, an OSC 8 hyperlink, an OSC 0 window title, a C1 CSI, an escaped-looking tag
HOSTILE = ["[/x]", "[bold red]kitchen[/]", "\x1b]8;;http://x\x07link\x1b]8;;\x07",
           "\x1b]0;title\x07", "\x9b31m", "\\[bold red]X"]
#: the object name put into the first action's argument
OBJECT = "[bold red]kitchen[/]"
#: the plan nodes n0..n5 get the hostile names as ids
RENAMED = {f"n{i}": h for i, h in enumerate(HOSTILE)}
#: any character a terminal must not receive from the program (its own SGR codes aside)
CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f\ud800-\udfff]")


def base_graph() -> dict[str, Any]:
    """The plan graph ``hecg graph --task 27_2`` prints, as JSON."""
    from hecg.episodes.episode import EpisodeConfig, build_plan, make_env

    cfg = EpisodeConfig(TASK)
    graph, _ = build_plan(cfg, make_env(cfg))
    return graph.to_json()


def hostile_graph(graph: dict[str, Any]) -> dict[str, Any]:
    """``graph`` with nodes n0..n5 renamed to :data:`HOSTILE` and :data:`OBJECT` as the first
    action's object name (its id unchanged, so the episode runs as before)."""
    g = json.loads(json.dumps(graph))

    def name(x):
        return RENAMED.get(x, x)

    g["root"] = name(g["root"])
    for n in g["nodes"]:
        n["id"] = name(n["id"])
        if n.get("corrects"):
            n["corrects"] = name(n["corrects"])
    for e in g["edges"]:
        e["source"], e["target"] = name(e["source"]), name(e["target"])
    first = next(n for n in g["nodes"] if n["id"] == HOSTILE[0])
    first["action"]["args"][0][0] = OBJECT
    return g


def flat(text: str) -> str:
    """``text`` with every run of white space one space (lines wrap where they like)."""
    return " ".join(text.split())


def assert_shown(out: str, *names: str) -> None:
    """Each name is in ``out`` as it is, its control characters written as escapes."""
    shown = flat(out)
    for name in names:
        assert flat(visible(name)) in shown, f"{visible(name)!r} not shown in:\n{out}"


def assert_no_control(out: str) -> None:
    """No control character (newlines aside) in ``out``."""
    found = CONTROL.search(out)
    assert found is None, f"control character {found.group()!r} in {out!r}"


def rewrite_session(src: Path, dst: Path, header: dict | None = None,
                    footer: dict | None = None, edit=None) -> Path:
    """A copy of session ``src`` written by :class:`SessionWriter` to ``dst``: ``header``
    fields replaced, ``edit(index, event)`` applied to each step's event, ``footer`` last."""
    s = read_session(src)
    with SessionWriter(dst, {**s.header, **(header or {})}) as w:
        for n, rec in enumerate(s.steps):
            rec = json.loads(json.dumps(rec))
            if edit is not None:
                edit(n, rec["event"])
            w.write_step({k: v for k, v in rec.items() if k != "type"})
        end = footer if footer is not None else (s.footer or {})
        w.close({k: v for k, v in end.items() if k != "type"})
    return dst
