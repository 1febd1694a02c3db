"""Sharing experience: an experience store written as a JSON experience file, and a JSON
file's episodes added to a store (``python -m hecg.ccgr export STORE OUT.json`` /
``import IN.json STORE``).

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> ExperienceGraph().save(d / "empty.json")
>>> import_json(d / "empty.json", d / "xp.sqlite"), export_json(d / "xp.sqlite", d / "out.json")
(0, 0)
"""

from __future__ import annotations

import os
import sqlite3
import sys
from pathlib import Path

from hecg.ccgr.model import ExperienceGraph
from hecg.ccgr.store import ExperienceStore, is_store, updating
from hecg.exceptions import ConfigError, HECGError


def export_json(store: str | os.PathLike[str], out: str | os.PathLike[str]) -> int:
    """Write the store at ``store`` as a JSON experience file; returns its episodes."""
    xs = ExperienceStore(store, readonly=True)
    try:
        xg = xs.to_graph()
    finally:
        xs.close()
    xg.save(out)
    return len(xg.episodes)


def import_json(src: str | os.PathLike[str], store: str | os.PathLike[str]) -> int:
    """Add the episodes of the JSON experience file ``src`` to ``store`` (created if
    absent) in one transaction; returns how many were added."""
    xg = ExperienceGraph.load(src)
    with updating(store) as xs:
        return xs.add_graph(xg)


def main(argv: list[str] | None = None) -> int:
    """``python -m hecg.ccgr export STORE OUT.json | import IN.json STORE``."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        if len(args) != 3 or args[0] not in ("export", "import"):
            raise ConfigError("usage: python -m hecg.ccgr export STORE OUT.json | "
                              "import IN.json STORE")
        verb, a, b = args
        if verb == "export":
            if not Path(a).exists():
                raise ConfigError(f"{a}: no such file (the experience store to export)")
            if not is_store(a) or not Path(a).is_file():
                raise ConfigError(f"{a} is not an experience store (.sqlite or .db)")
            from hecg.io.safeio import output_path

            output_path("export", b, inputs=[a], error=ConfigError)
            n = export_json(a, b)
        else:
            if not is_store(b):
                raise ConfigError(f"{b} should be named *.sqlite or *.db")
            n = import_json(a, b)
    except HECGError as exc:
        sys.stderr.write(f"hecg: error: {exc}\n")
        return getattr(exc, "exit_code", 2)
    except sqlite3.DatabaseError as exc:
        sys.stderr.write(f"hecg: error: an experience store cannot be read: it is damaged "
                         f"({str(exc)[:120]})\n")
        return 2
    print(f"{verb}ed {n} episodes")
    return 0


__all__ = ["export_json", "import_json", "main"]
