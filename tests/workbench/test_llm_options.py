"""``--phi`` and ``--llm-cache`` in hecg-tui and the notebook: the episode scores its
decisions from the recorded-Phi file, and a bad cache or Phi file is one line before the
app starts."""

from __future__ import annotations

import json

import pytest

from hecg.exceptions import ConfigError
from hecg.llm.phi_record import PhiFromFile, write_phi_file
from workbench.notebook import Stepper
from workbench.tui.app import make_app

CTX = {"task": "27_2 Wash teeth", "action": "a", "error": "E", "source": "S", "failures": 1,
       "options": [["corr", "retry", "n1"], ["fb", "replan", "fb.replan"]]}


def test_tui_and_notebook_take_a_recorded_phi_file(tmp_path):
    phi = tmp_path / "phi.jsonl"
    write_phi_file(phi, [{"context": CTX, "phi": [0.7, 0.2], "model": "m"}])
    app = make_app(["--task", "27_2", "--phi", str(phi), "--llm-cache", "off",
                    "--no-session", "--fault-rate", "0.5", "--seed", "3"])
    scorer = app.driver.ex.policy.phi
    assert isinstance(scorer, PhiFromFile) and scorer.table
    app.driver.close("interrupted")
    st = Stepper.for_task("27_2", record=False, phi=str(phi), fault_rate=0.5, seed=3)
    assert isinstance(st.executor.policy.phi, PhiFromFile)
    st.run(background=False)
    decisions = [ev for ev in st.executor.events
                 if len([s for s in ev.scores if s.admissible]) >= 2]
    assert decisions
    # none of this episode's contexts is in the file: each decision counted, Phi = 0
    assert st.executor.policy.phi.missing == len(decisions)
    assert all(s.Phi == 0.0 for ev in decisions for s in ev.scores)
    assert json.loads(phi.read_text().splitlines()[0])["format"] == "hecg-phi"


def test_a_bad_cache_file_stops_the_tui_before_it_starts(tmp_path):
    bad = tmp_path / "answers.sqlite"
    bad.write_text("not a cache\n")
    with pytest.raises(ConfigError, match="not an hecg answer cache"):
        make_app(["--task", "27_2", "--llm", "embedded", "--llm-cache", str(bad),
                  "--no-session"])
