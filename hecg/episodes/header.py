"""A session header's policy and world, read as untrusted input.

A header's ``policy`` may name the error matrix's table files (``signatures``,
``error_matrix``, ``likelihoods``) and its ``world`` a likelihood table
(``world.emc.likelihoods``). On the command line those are the user's own choice; in a
session someone sent, they are not: a header that could name any path would make replay
read ``/dev/zero``, a FIFO or another user's file. So a header's table reference resolves
only to

* a table shipped with hecg (``null``, or a packaged likelihood name such as
  ``"realistic"``), or
* a table carried inside the session: the header's ``tables`` object maps each file the
  episode read to its text (:func:`carried_tables` writes it when the session is
  recorded), and the reference is replaced by a private copy of that text;

anything else is refused in one line. The texts are size-capped
(:data:`hecg.io.safeio.LIMITS` ``["table"]``) like every table read.

Examples
--------
>>> from hecg.exceptions import SessionCorruptError
>>> header_policy({"policy": {"signatures": "/dev/zero"}}, where="s.jsonl: line 1",
...               error=SessionCorruptError)
Traceback (most recent call last):
...
hecg.exceptions.SessionCorruptError: s.jsonl: line 1: policy: key 'signatures' names a table file the session does not carry ('/dev/zero'); a session may name only the shipped tables or tables it carries
>>> header_policy({}, where="s", error=SessionCorruptError).signatures is None
True
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from hecg.core.emc import packaged_likelihoods
from hecg.core.params import PolicyParams
from hecg.exceptions import ConfigError, HECGError
from hecg.io import safeio
from hecg.io.records import short

#: the policy keys that name a table file
TABLE_KEYS = ("signatures", "error_matrix", "likelihoods")

#: the most tables a header may carry
MAX_TABLES = 8

_FOLDER: list[Path] = []


def _private_folder() -> Path:
    if not _FOLDER:
        folder = Path(tempfile.mkdtemp(prefix="hecg-tables-"))
        atexit.register(shutil.rmtree, folder, True)
        _FOLDER.append(folder)
    return _FOLDER[0]


def _copy_of(text: str) -> str:
    """A private file holding ``text`` (named by its digest), for the error matrix to read."""
    data = text.encode("utf-8")
    path = _private_folder() / f"{hashlib.sha256(data).hexdigest()[:32]}.tsv"
    if not path.exists():
        safeio.atomic_write(path, data, protect=False)
    return str(path)


def carried_tables(policy: PolicyParams, world_likelihoods: str | None) -> dict[str, str]:
    """The text of every table file (not a shipped table) ``policy`` and the world name, by
    its path as named: what a session header carries in ``tables``.

    >>> carried_tables(PolicyParams(), "realistic")
    {}
    """
    names = [getattr(policy, k) for k in TABLE_KEYS] + [world_likelihoods]
    shipped = set(packaged_likelihoods())
    out: dict[str, str] = {}
    for name in names:
        if name and name not in shipped and name not in out:
            out[name] = safeio.read_text(name, kind="table", error=ConfigError,
                                         what=f"table {name}")
    return out


def _tables(header: dict[str, Any], where: str, error: type[HECGError]) -> dict[str, str]:
    tables = header.get("tables")
    if tables is None:
        return {}
    if not isinstance(tables, dict) or len(tables) > MAX_TABLES or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in tables.items()):
        raise error(f"{where}: field 'tables' must be an object of at most {MAX_TABLES} "
                    f"file names and their texts")
    for name, text in tables.items():
        if len(text) > safeio.LIMITS["table"]:
            raise error(f"{where}: field 'tables': the table {short(name)!r} is too large")
        try:
            text.encode("utf-8")
        except UnicodeEncodeError:
            raise error(f"{where}: field 'tables': the table {short(name)!r} is not "
                        f"text") from None
    return tables


def resolve_reference(value: Any, tables: dict[str, str], *, key: str, where: str,
                      error: type[HECGError], names: bool) -> str | None:
    """A header's table reference as a path the error matrix may read (``None``: the
    shipped table); ``names``: a packaged likelihood name is a shipped table too."""
    if value is None or value == "":
        return value
    if not isinstance(value, str):
        return value            # the policy's or world's own check names the wrong kind
    if names and value in packaged_likelihoods():
        return value
    if value in tables:
        return _copy_of(tables[value])
    raise error(f"{where}: key {key!r} names a table file the session does not carry "
                f"({safeio.quote(value)}); a session may name only the shipped tables or "
                f"tables it carries")


def header_policy(header: dict[str, Any], *, where: str,
                  error: type[HECGError]) -> PolicyParams:
    """The policy parameters a session header records (the defaults without any), its
    table references resolved as the module notes say."""
    policy = header.get("policy")
    if policy is None:
        return PolicyParams()
    if not isinstance(policy, dict):
        raise error(f"{where}: policy: the policy parameters must be a JSON object")
    tables = _tables(header, where, error)
    policy = dict(policy)
    for key in TABLE_KEYS:
        if key in policy:
            policy[key] = resolve_reference(policy[key], tables, key=key,
                                            where=f"{where}: policy", error=error,
                                            names=key == "likelihoods")
    return PolicyParams.from_json(policy, where=f"{where}: policy", error=error)


def header_world(header: dict[str, Any], *, where: str, error: type[HECGError]) -> Any:
    """The header's ``world`` block with its likelihood table resolved (``None``: none)."""
    world = header.get("world")
    if not isinstance(world, dict):
        return world
    emc = world.get("emc")
    if not isinstance(emc, dict) or "likelihoods" not in emc:
        return world
    tables = _tables(header, where, error)
    value = resolve_reference(emc["likelihoods"], tables, key="emc.likelihoods",
                              where=f"{where}: world", error=error, names=True)
    return {**world, "emc": {**emc, "likelihoods": value}}


def portable(params: PolicyParams) -> PolicyParams:
    """``params`` without table file paths (a shipped likelihood name stays): what learning
    writes, so that no path read from an input reaches its output.

    >>> portable(PolicyParams(signatures="/tmp/x.tsv", likelihoods="realistic")).signatures
    """
    shipped = set(packaged_likelihoods())
    return params.replace(**{k: None for k in TABLE_KEYS
                             if getattr(params, k) and getattr(params, k) not in shipped})


def is_carried_copy(path: str | os.PathLike[str] | None) -> bool:
    """Whether ``path`` is a private copy of a carried table (this process's)."""
    return bool(path) and bool(_FOLDER) and Path(path).parent == _FOLDER[0]


__all__ = ["TABLE_KEYS", "carried_tables", "header_policy", "header_world",
           "resolve_reference", "portable", "is_carried_copy"]
