"""A step's observation JSON and its world diff are made when first read, and read the same
as if they had been made at the step."""

import copy
import pickle

import pytest

import hecg.envs.virtualhome_state as vh_state
from hecg.episodes.episode import EpisodeConfig, start_episode


@pytest.fixture
def diffs_made_at_the_step(monkeypatch):
    """Every StepDiff of the episode, with the diff made eagerly when it was created."""
    pairs = []
    init = vh_state.StepDiff.__init__

    def recording(self, old, new, graph, ids):
        init(self, old, new, graph, ids)
        pairs.append((self, vh_state.delta_diff(old, new, graph, ids)))

    monkeypatch.setattr(vh_state.StepDiff, "__init__", recording)
    return pairs


@pytest.mark.parametrize("world", ["ideal", "realistic"])
def test_a_diff_read_at_the_end_is_the_one_made_at_the_step(diffs_made_at_the_step, world):
    for task in ("27_2", "11_1", "158_1"):
        ep = start_episode(EpisodeConfig(task, "full", seed=2, fault_rate=0.3, world=world),
                           record=False)
        ep.run()
        ep.close()
    assert len(diffs_made_at_the_step) > 20
    for lazy, eager in diffs_made_at_the_step:
        assert dict(lazy) == eager


def test_events_keep_the_observation_until_read_and_copy_as_json():
    ep = start_episode(EpisodeConfig("27_2", "full", seed=3, fault_rate=0.3), record=False)
    ep.run()
    ev = next(e for e in ep.executor.events if e.kind == "action")
    assert not isinstance(ev.__dict__["_observation"], dict)     # nobody has read it yet
    copied = copy.deepcopy(ev)
    assert isinstance(copied.__dict__["_observation"], dict)
    assert copied.observation == ev.observation
    assert isinstance(ev.__dict__["_observation"], dict)         # written out once
    assert pickle.loads(pickle.dumps(ev)) == ev
    assert ev.to_json()["observation"] is ev.observation


def test_a_step_diff_copies_and_pickles_as_a_plain_dict():
    ep = start_episode(EpisodeConfig("27_2", "full"), record=False)
    obs = ep.executor.env.execute(ep.executor.graph.node("n0").action)
    assert isinstance(obs.diff, vh_state.StepDiff)
    for plain in (copy.deepcopy(obs.diff), pickle.loads(pickle.dumps(obs.diff))):
        assert type(plain) is dict and plain == obs.diff
    assert obs.to_json()["diff"] == dict(obs.diff)
