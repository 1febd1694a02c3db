"""Fixtures of every test: the LLM answer cache of each test lives in its own temporary
folder (``XDG_CACHE_HOME``), never in the real home, and no cache opened by one test is
seen by another; and how pytest-xdist spreads the tests over its workers."""

from __future__ import annotations

import pytest

#: tests that run each in a fresh folder of their own and share nothing: spread one by one
#: over the workers (the pages of the docs, tens of seconds each)
SPREAD = ("tests/test_docs.py::test_page_blocks_run[",)


def pytest_collection_modifyitems(config, items):
    """Under ``--dist loadgroup`` each file's tests stay on one worker (its module fixtures,
    the Ray head among them, are built once, as in a serial run), but for :data:`SPREAD`,
    which go to whichever worker is free: one file of long tests no longer keeps a worker
    busy alone at the end of the run."""
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:
            continue
        spread = item.nodeid.startswith(SPREAD)
        item.add_marker(pytest.mark.xdist_group(item.nodeid if spread else item.nodeid.split("::")[0]))


@pytest.fixture(autouse=True)
def private_llm_cache(tmp_path_factory, monkeypatch):
    from hecg.llm.cache import close_caches

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("xdg-cache")))
    close_caches()
    yield
    close_caches()
