"""``hecg learn --from human``: labelled decisions of real sessions, the fit, the policy file.

The sessions are real episodes. A "human" at every failed decision takes the edge of
lowest logged cost ``C`` (by :meth:`Executor.override` when the policy chose another one);
the episodes price a retry at 0.9, so the default policy (which values the retry's ``Q``)
disagrees with that person on most such decisions.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from hecg.core.events import HumanAnswer
from hecg.core.params import PolicyParams
from hecg.core.policy import FIXED_PRIORITY
from hecg.episodes.episode import EpisodeConfig, start_episode
from hecg.exceptions import ConfigError, SessionCorruptError
from hecg.learning import decisions as dec
from hecg.learning import fit as fitting
from hecg.records.session import read_session
from tests.hecg.cli_helpers import hecg, one_error_line

TASKS = ("3_1", "6_1", "7_1", "11_1", "12_2", "15_2", "16_2", "21_2")
POLICY = {"handler_cost": {"retry": 0.9}}


def lowest_cost(scores):
    """The person of these tests: the admissible edge of lowest C (the first logged)."""
    return min((s for s in scores if s.admissible), key=lambda s: s.C).key


def hidden_argmax(scores, w=(1.0, 3.0, 1.0)):
    """An operator whose weights are (1, 3, 1): the argmax of Q - 3 C - R."""
    adm = [s for s in scores if s.admissible]
    return max(adm, key=lambda s: (w[0] * s.Q - w[1] * s.C - w[2] * s.R,
                                   -FIXED_PRIORITY[s.kind])).key


def record(task: str, seed: int, folder: Path, choose=lowest_cost, answer=None) -> Path:
    """Run one real episode, overriding the policy where ``choose`` differs from it."""
    ep = start_episode(EpisodeConfig(task, "full", seed=seed, fault_rate=0.5,
                                     hardware_rate=0.2 if answer else 0.0, policy=POLICY),
                       session_dir=folder)
    ex = ep.executor
    while not ex.done:
        esc = ex.pending_escalation()
        if esc is not None:
            ex.resume(answer(esc, ex) if answer else ep.human(esc))
            continue
        ev = ex.step()
        if ev.kind == "action" and ev.failed and ev.chosen and not ex.done:
            key = choose(ev.scores)
            if key is not None and key != ev.chosen:
                ex.override(key)
    return Path(ep.close().session)


def mark_operator(path: Path, name: str = "example") -> None:
    """Name a simulated operator in a session's header configuration (``config.operator``)."""
    lines = path.read_bytes().split(b"\n")
    head = json.loads(lines[0])
    head["config"]["operator"] = name
    lines[0] = json.dumps(head, sort_keys=True, separators=(",", ":")).encode()
    path.write_bytes(b"\n".join(lines))


def snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {str(p): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def human_sessions(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("human")
    for task in TASKS:
        for seed in (0, 1):
            record(task, seed, folder)
    return folder


@pytest.fixture(scope="module")
def operator_sessions(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("operator")
    for task in TASKS:
        for seed in (0, 1, 2):
            mark_operator(record(task, seed, folder, choose=hidden_argmax))
    return folder


# -- the decisions -----------------------------------------------------------------------------
def test_overrides_are_labelled_choices_among_the_logged_edges(human_sessions):
    got = dec.harvest(dec.session_paths([human_sessions]))
    assert len(got.sessions) == 2 * len(TASKS)
    assert got.decisions and {d.source for d in got.decisions} == {"override"}
    for d in got.decisions[:20]:
        events = read_session(d.session).steps
        action, override = events[d.step]["event"], events[d.step + 1]["event"]
        assert action["kind"] == "action" and override["kind"] == "override"
        assert d.chosen == override["chosen"] != action["chosen"]
        logged = {s["key"]: s for s in action["scores"] if s["admissible"]}
        assert set(d.keys) == set(logged)
        for key, terms in zip(d.keys, d.terms, strict=True):
            assert terms == tuple(logged[key][t] for t in ("Q", "C", "R", "Phi"))
        assert min(t[1] for t in d.terms) == d.terms[d.label][1]


def test_operator_agreements_count_as_decisions(operator_sessions):
    got = dec.harvest(dec.session_paths([operator_sessions]))
    by = got.by_source()
    assert by["override"] > 0 and by["operator"] > 0
    agreed = [d for d in got.decisions if d.source == "operator"]
    # the operator agreed: the label is the policy's own choice, so the defaults agree
    assert fitting.evaluate(fitting.pack(agreed), PolicyParams(**POLICY))["agreement"] == 1.0


def test_l4_answers_label_the_escalated_decision(tmp_path):
    def answer(esc, ex):
        return HumanAnswer("replan")

    path = record("27_2", 1, tmp_path, choose=lambda scores: None, answer=answer)
    got = dec.harvest([path])
    answers = [d for d in got.decisions if d.source == "answer"]
    assert answers, got.skipped
    for d in answers:
        assert d.chosen.endswith(":fb/replan") and d.chosen.startswith(f"{d.node}>")


def test_other_variants_are_left_out(tmp_path):
    ep = start_episode(EpisodeConfig("27_2", "no_cost", seed=1, fault_rate=0.5),
                       session_dir=tmp_path)
    ep.run()
    path = Path(ep.close().session)
    got = dec.harvest([path])
    assert got.decisions == [] and got.skipped["variant"] == 1


def test_the_split_by_task_is_stable():
    ids = [f"{i}_1" for i in range(400)]
    held = [dec.heldout_task(t) for t in ids]
    assert held == [dec.heldout_task(t) for t in ids]
    assert 0.2 < sum(held) / len(ids) < 0.4


# -- the fit -----------------------------------------------------------------------------------
def test_a_person_choosing_the_cheapest_edge_gives_a_large_beta(human_sessions):
    got = dec.harvest(dec.session_paths([human_sessions]))
    train, held = dec.split_by_task(got.decisions)
    assert train and held
    res = fitting.fit(fitting.pack(train))
    p = res.params
    assert res.converged
    assert p.beta > 2.0 and p.beta / max(p.alpha, 1e-9) > 1.5, p
    before = fitting.evaluate(fitting.pack(held), PolicyParams())
    after = fitting.evaluate(fitting.pack(held), p)
    assert after["agreement"] >= 0.95 > before["agreement"]
    assert after["loglik"] > before["loglik"]


def test_a_stronger_prior_keeps_the_weights_nearer_the_defaults(human_sessions):
    data = fitting.pack(dec.harvest(dec.session_paths([human_sessions])).decisions)
    loose = fitting.fit(data, prior=3.0).params
    tight = fitting.fit(data, prior=0.01).params
    assert abs(tight.beta - 1.0) < abs(loose.beta - 1.0)
    assert abs(tight.beta - 1.0) < 0.2


def test_the_gradient_is_the_likelihoods():
    from scipy.optimize import check_grad

    rng = np.random.default_rng(3)
    sizes = rng.integers(2, 6, 80)
    data = fitting.packed_arrays(rng.normal(size=(sizes.sum(), 4)), sizes,
                                 rng.integers(0, 2, 80))
    data.handler = rng.integers(0, 3, sizes.sum())
    data.handlers = ("a", "b", "c")
    theta = rng.normal(size=8)
    err = check_grad(lambda t: fitting.nll(t, data, 3)[0], lambda t: fitting.nll(t, data, 3)[1],
                     theta)
    assert err < 1e-4


def test_ties_are_broken_as_the_policy_breaks_them():
    # equal logits: the lower fixed priority of the kind wins (corr before fb), then the first
    terms = np.array([[1, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0]], dtype=float)
    pr = np.array([FIXED_PRIORITY["fb"], FIXED_PRIORITY["corr"], FIXED_PRIORITY["corr"],
                   FIXED_PRIORITY["opt"]])
    data = fitting.packed_arrays(terms, [4], [1], priority=pr)
    assert fitting.evaluate(data, PolicyParams())["agreement"] == 1.0
    data = fitting.packed_arrays(terms, [4], [2], priority=pr)
    assert fitting.evaluate(data, PolicyParams())["agreement"] == 0.0


# -- the command -------------------------------------------------------------------------------
def test_learn_on_the_operators_sessions(operator_sessions, tmp_path):
    before = snapshot(operator_sessions)
    out, report = tmp_path / "learned.json", tmp_path / "report.json"
    proc = hecg("learn", operator_sessions, "--out", out, "--json", report, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "held-out agreement" in proc.stdout
    rep = json.loads(report.read_text())
    for key in ("decisions", "train", "heldout", "agreement_before", "agreement_after",
                "loglik_before", "loglik_after", "params"):
        assert key in rep
    assert rep["decisions"] == rep["train"] + rep["heldout"] and rep["heldout"] > 0
    assert rep["agreement_after"] >= 0.95 and rep["agreement_after"] > rep["agreement_before"]
    assert rep["loglik_after"] > rep["loglik_before"]
    assert snapshot(operator_sessions) == before

    # the policy file: fitted numbers, provenance with each session's hash; --policy reads it
    doc = json.loads(out.read_text())
    assert doc["format"] == "hecg-policy" and doc["version"] == 1
    prov = doc["provenance"]
    assert prov["learned_from"] == "human" and prov["options"]["prior"] is None
    # the prior's scale chosen by cross-validation over the training tasks, and said so
    assert rep["prior"]["by"] == "cross-validation" and rep["prior"]["folds"] >= 2
    assert prov["options"]["prior_chosen"] == rep["prior"]["prior"] in fitting.PRIORS
    assert f"prior scale {rep['prior']['prior']:g}, " in proc.stdout
    assert "(by cross-validation)" in proc.stdout
    assert ("handler_cost" in rep["params"]) == rep["prior"]["costs"]
    # agreement per error type and per handler, and the ceiling under the softmax
    bd = rep["heldout_breakdown"]
    assert sum(v["n"] for v in bd["by_type"].values()) == rep["heldout"]
    assert sum(v["n"] for v in bd["by_handler"].values()) == rep["heldout"]
    ceil = rep["ceiling"]["heldout"]
    assert rep["agreement_after"] <= ceil["ceiling"] <= 1.0
    assert ceil["unreproducible"] == len(ceil["examples"]) or len(ceil["examples"]) == 20
    for s in prov["sessions"]:
        assert s["sha256"] == hashlib.sha256(Path(s["path"]).read_bytes()).hexdigest()
    assert {s["role"] for s in prov["sessions"]} == {"train", "heldout"}
    p = PolicyParams.load(out)
    assert p.beta == rep["params"]["beta"] and p.temperature == rep["params"]["temperature"]
    run = hecg("run", "--task", "27_2", "--seed", "1", "--fault-rate", "0.3", "--policy", out,
               "--no-session", "-q", cwd=tmp_path)
    assert run.returncode == 0, run.stderr


def test_heldout_inputs_and_costs(human_sessions, operator_sessions, tmp_path):
    out, report = tmp_path / "p.json", tmp_path / "r.json"
    proc = hecg("learn", human_sessions, "--heldout", operator_sessions, "--costs",
                "--out", out, "--json", report, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(report.read_text())
    assert rep["split"] == "heldout inputs"
    n_human = len(dec.harvest(dec.session_paths([human_sessions])).decisions)
    assert rep["train"] == n_human and rep["heldout"] > 0
    assert "handler_cost" in rep["params"]
    p = PolicyParams.load(out)
    assert p.cost("retry") == rep["params"]["handler_cost"]["retry"]


def test_a_given_prior_is_used_as_given(operator_sessions, tmp_path):
    out, report = tmp_path / "p.json", tmp_path / "r.json"
    proc = hecg("learn", operator_sessions, "--prior", "2.5", "--out", out, "--json", report,
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(report.read_text())["prior"] == {"prior": 2.5, "costs": False,
                                                       "by": "--prior"}


def test_ceiling_names_a_decision_no_weights_reproduce():
    # the chosen edge is worse on every term: higher cost and risk, lower value, same Phi
    terms = [[0.2, 1.0, 0.5, 0.0], [0.9, 0.1, 0.0, 0.0]] * 1 + [[0.9, 0.1, 0.0, 0.0],
                                                               [0.2, 1.0, 0.5, 0.0]]
    data = fitting.packed_arrays(terms, [2, 2], [0, 0], priority=[1, 0, 1, 0])
    ds = [dec.Decision("s", "t", 0, i, "n", "operator", 0, ("a", "b"), ("corr", "corr"),
                       ("retry", "refind"), tuple(map(tuple, terms[2 * i:2 * i + 2])),
                       "Timeout") for i in range(2)]
    got = fitting.ceiling(ds, data, PolicyParams())
    assert got["ceiling"] == 0.5 and got["unreproducible"] == 1
    assert got["examples"][0]["step"] == 0 and got["examples"][0]["type"] == "Timeout"


def test_base_parameters_are_kept_where_not_fitted(human_sessions, tmp_path):
    base = tmp_path / "base.json"
    base.write_text(json.dumps(PolicyParams(max_replans=5, risk_edge=0.5).dump()))
    out = tmp_path / "p.json"
    proc = hecg("learn", human_sessions, "--base", base, "--out", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    p = PolicyParams.load(out)
    assert (p.max_replans, p.risk_edge) == (5, 0.5) and p.beta != 1.0


def _damaged(src: Path, folder: Path) -> Path:
    folder.mkdir()
    lines = src.read_bytes().split(b"\n")
    lines[3] = b'{"type": "step", "event": '
    bad = folder / "bad.jsonl"
    bad.write_bytes(b"\n".join(lines))
    return bad


def test_bad_inputs_are_one_line_and_touch_nothing(human_sessions, tmp_path):
    (tmp_path / "empty").mkdir()
    plain = tmp_path / "plain"
    plain.mkdir()
    ep = start_episode(EpisodeConfig("27_2", seed=1), session_dir=plain)
    ep.run()
    ep.close()
    bad = _damaged(next(human_sessions.glob("*.jsonl")), tmp_path / "damaged")
    out = tmp_path / "p.json"
    cases = [(["learn", tmp_path / "empty"], "no session files"),
             (["learn", tmp_path / "missing"], "no such file"),
             (["learn", bad], "line 4"),
             (["learn", plain], "no decisions found"),
             (["learn", "--out", out], "INPUT")]
    for args, words in cases:
        before = snapshot(tmp_path)
        full = args if "--out" in args else [*args, "--out", out]
        line = one_error_line(hecg(*full, cwd=tmp_path))
        assert words in line, line
        assert snapshot(tmp_path) == before and not out.exists()
    # an output that would overwrite an input or a session
    session = next(plain.glob("*.jsonl"))
    line = one_error_line(hecg("learn", human_sessions, "--out", session, cwd=tmp_path))
    assert "recorded session" in line


def test_damaged_step_events_are_session_errors(human_sessions, tmp_path):
    src = next(human_sessions.glob("*.jsonl"))
    lines = src.read_bytes().split(b"\n")
    rec = json.loads(lines[2])
    rec["event"] = {"kind": "action"}        # no index, no node
    lines[2] = json.dumps(rec).encode()
    bad = tmp_path / "bad.jsonl"
    bad.write_bytes(b"\n".join(lines))
    # (checked by the one reader of step records, as replay checks them)
    with pytest.raises(SessionCorruptError, match=r"bad\.jsonl: line 3: .*no field 'event\.index'"):
        dec.harvest([bad])
    with pytest.raises(ConfigError, match="no input"):
        dec.session_paths([])


def test_both_takes_the_weights_from_the_decisions_and_the_table_from_outcomes(
        human_sessions, tmp_path):
    if importlib.util.find_spec("hecg.learning.outcomes") is None:
        line = one_error_line(hecg("learn", human_sessions, "--from", "both", "--out",
                                   tmp_path / "p.json", cwd=tmp_path))
        assert "not available" in line
        return
    human, both = tmp_path / "human.json", tmp_path / "both.json"
    for source, out in (("human", human), ("both", both)):
        proc = hecg("learn", human_sessions, "--from", source, "--out", out, "--json",
                    tmp_path / f"{source}-report.json", cwd=tmp_path, timeout=600)
        assert proc.returncode == 0, proc.stderr
    a, b = PolicyParams.load(human), PolicyParams.load(both)
    assert (a.alpha, a.beta, a.temperature) == (b.alpha, b.beta, b.temperature)
    # the table from outcomes only where its cross-validated effect is an improvement
    improved = json.loads((tmp_path / "both-report.json").read_text())["outcomes"]["improved"]
    assert bool(b.value_table) == improved and not a.value_table
    assert improved or ("not improved" in proc.stdout)
    assert json.loads(both.read_text())["provenance"]["learned_from"] == "both"


def test_policy_files_carry_provenance(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps(PolicyParams(beta=2.5).dump({"learned_from": "human"})))
    assert PolicyParams.load(path).beta == 2.5
    path.write_text(json.dumps({**PolicyParams().dump(), "provenance": [1]}))
    with pytest.raises(ConfigError, match="provenance"):
        PolicyParams.load(path)


def dev_tasks() -> list[str]:
    text = (Path(__file__).resolve().parents[2] / "benchmarks" / "dev_tasks.txt").read_text()
    return [ln.split("#")[0].strip() for ln in text.splitlines() if ln.split("#")[0].strip()]


def test_the_careful_operator_is_learned_on_heldout_tasks_and_seeds(tmp_path):
    """The shipped careful operator on the dev tasks, trained on the training tasks' seeds
    0-1 and judged on the held-out tasks' seeds 2-3: the learned parameters agree with it
    more often than the defaults. (Its rules are lexicographic, value then cost, which a
    linear logit matches only in part; on the larger set of
    ``benchmarks/learn_operator.py`` the agreement is above 95 %.)"""
    from hecg.episodes.episode import run_episode

    train, held = tmp_path / "train", tmp_path / "held"
    for task in dev_tasks():
        out, seeds = (held, (2, 3)) if dec.heldout_task(task) else (train, (0, 1))
        for seed in seeds:
            run_episode(EpisodeConfig(task, "full", seed=seed, fault_rate=0.3,
                                      operator="careful"), session_dir=out)
    got = dec.harvest(dec.session_paths([train]))
    assert got.by_source()["operator"] > 0 and got.by_source()["override"] > 0
    report = tmp_path / "r.json"
    proc = hecg("learn", train, "--heldout", held, "--out", tmp_path / "p.json", "--json",
                report, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(report.read_text())
    assert rep["heldout"] >= 100
    assert rep["agreement_after"] >= 0.85 and rep["agreement_after"] > rep["agreement_before"]
    assert rep["loglik_after"] > rep["loglik_before"]


def test_choose_prior_cross_validates_over_tasks():
    # a cost-driven chooser on synthetic decisions of 12 tasks: the cheapest edge always
    import numpy as np

    rng = np.random.default_rng(3)
    ds = []
    for i in range(240):
        terms = tuple((float(rng.uniform()), float(rng.uniform(0, 2)), 0.0, 0.0)
                      for _ in range(3))
        label = min(range(3), key=lambda j: terms[j][1])
        ds.append(dec.Decision("s", f"t{i % 12}", 0, i, "n", "operator", label,
                               ("a", "b", "c"), ("corr",) * 3, ("retry", "refind", "replan"),
                               terms, "Timeout"))
    got = fitting.choose_prior(ds, costs=None)
    assert got["folds"] == 3 and got["prior"] in fitting.PRIORS
    assert len(got["by_prior"]) == 2 * len(fitting.PRIORS)
    assert max(r["agreement"] for r in got["by_prior"]) >= 0.95
    one = fitting.choose_prior(ds[:1])
    assert one["prior"] is None and "fewer than two tasks" in one["why"]


def test_nothing_held_out_is_said(human_sessions, tmp_path):
    """Sessions of training tasks only: no held-out figures to show, and a warning."""
    train = [p for p in sorted(human_sessions.glob("*.jsonl"))
             if not dec.heldout_task(read_session(p).header["task_id"])]
    assert train
    proc = hecg("learn", *train, "--out", tmp_path / "o.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "hecg: warning: nothing is held out" in proc.stderr
    assert "held-out agreement and log likelihood: none (nothing held out)" in proc.stdout
    assert "- before" not in proc.stdout
