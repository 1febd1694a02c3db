"""The embedded model, really run: it plans a VirtualHome task, the plan becomes a graph, the
executor runs it, and the session replays without the model. Quality is not asserted; the
plumbing is."""

from __future__ import annotations

import json

import pytest

from hecg.exceptions import HECGError
from hecg.llm import embedded
from hecg.llm.select import clear_cache
from hecg.records.session import read_session
from hecg.research.replay import check_session
from tests.hecg.cli_helpers import hecg

pytestmark = pytest.mark.skipif(not embedded.available(),
                                reason="llama-cpp-python or the packaged model is missing")
DEAD = "127.0.0.1:9"


def test_structured_answer_follows_the_schema():
    b = embedded.EmbeddedBackend(timeout=120)
    schema = {"type": "object", "properties": {"items": {
        "type": "array", "minItems": 2, "maxItems": 3,
        "items": {"type": "string", "enum": ["cup", "sink"]}}}, "required": ["items"]}
    r = b.chat([{"role": "user", "content": "List two kitchen things."}], schema, max_tokens=40)
    items = json.loads(r.text)["items"]
    assert 2 <= len(items) <= 3 and set(items) <= {"cup", "sink"}
    assert r.tokens_in > 0 and r.tokens_out > 0 and r.latency_s > 0
    assert embedded.load(b.model) is embedded.load(b.model)      # loaded once


def test_timeout_stops_generation():
    b = embedded.EmbeddedBackend(timeout=0.01)
    with pytest.raises(HECGError, match="did not answer within"):
        b.chat([{"role": "user", "content": "Write a long story."}], None, max_tokens=400)


@pytest.mark.slow
def test_no_server_plans_with_the_embedded_model_and_replays_without_it(tmp_path, monkeypatch):
    proc = hecg("run", "--task", "11_1", "--planner", "llm", "--ollama-host", DEAD,
                "--fault-rate", "0.2", "--seed", "1", "--sessions", tmp_path, "-q",
                cwd=tmp_path, timeout=600)
    assert proc.returncode in (0, 1), proc.stderr
    assert "Traceback" not in proc.stderr
    assert (f"llm: embedded:{embedded.DEFAULT_MODEL} answers (no Ollama server with a model "
            f"at {DEAD})") in proc.stdout
    (path,) = tmp_path.glob("*.jsonl")
    s = read_session(path)
    assert s.header["config"]["llm"] == f"embedded:{embedded.DEFAULT_MODEL}"
    plan_call = s.header["llm_calls"][0]
    assert plan_call["model"] == f"embedded:{embedded.DEFAULT_MODEL}"
    assert plan_call["purpose"] == "plan"
    assert json.loads(plan_call["response"])["steps"]            # grammar-constrained JSON
    assert s.header["plan_graph"]["nodes"]

    def no_model(*a, **k):
        raise AssertionError("replay asked a model")

    clear_cache()
    monkeypatch.setattr(embedded, "load", no_model)
    monkeypatch.setattr("hecg.llm.select.make_backend", no_model)
    assert check_session(path) == len(s.steps)
