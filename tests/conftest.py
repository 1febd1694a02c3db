"""Fixtures of every test: the LLM answer cache of each test lives in its own temporary
folder (``XDG_CACHE_HOME``), never in the real home, and no cache opened by one test is
seen by another."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def private_llm_cache(tmp_path_factory, monkeypatch):
    from hecg.llm.cache import close_caches

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("xdg-cache")))
    close_caches()
    yield
    close_caches()
