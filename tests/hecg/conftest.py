"""Fixtures the LLM tests share: the wire-format Ollama test server and fresh backends."""

from __future__ import annotations

import pytest

from hecg.llm.select import clear_cache
from tests.hecg.llm_answers import Recorded
from tests.hecg.ollama_server import OllamaTestServer


@pytest.fixture
def server():
    """An Ollama test server with one model, ``m:latest``, answering recorded plans."""
    with OllamaTestServer(models=["m:latest"], answer=Recorded()) as srv:
        yield srv


@pytest.fixture
def fresh_backends():
    """No backend cached from another test, before or after this one."""
    clear_cache()
    yield
    clear_cache()
