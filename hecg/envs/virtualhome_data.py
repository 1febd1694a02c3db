"""The VirtualHome dataset of eai-eval, scene 1: task ids and names, gold programs, initial
scene graphs and goals, and the action vocabulary, read once per process.

Examples
--------
>>> task_name("11_1"), [a.name for a in gold_program("11_1")][:2]
('Turn on light', ['WALK', 'WALK'])
>>> load_task("11_1").node_goals
({'id': 1000, 'class_name': 'floor_lamp', 'state': 'ON'},)
"""

from __future__ import annotations

import difflib
import json
import os
import re
from dataclasses import dataclass
from functools import cache, cached_property, lru_cache
from typing import Any

import virtualhome_eval
from virtualhome_eval.simulation.evolving_graph import eval_utils
from virtualhome_eval.simulation.evolving_graph import utils as vh_utils
from virtualhome_eval.simulation.evolving_graph.environment import EnvironmentGraph
from virtualhome_eval.simulation.evolving_graph.scripts import Action as SimAction

from hecg.core.environment import Action
from hecg.envs.goals import split_goals
from hecg.exceptions import EnvSetupError, UnknownTaskError

CHARACTER_ID = 65
"""The acting character of scene 1."""

SCENE_ID = 1
PACKAGE_ROOT = os.path.dirname(virtualhome_eval.__file__)
DATASET_ROOT = os.path.join(PACKAGE_ROOT, "dataset",
                            "programs_processed_precond_nograb_morepreconds")
RESOURCE_ROOT = os.path.join(PACKAGE_ROOT, "resources", "virtualhome")
_RUN_DIR = os.path.join(f"TrimmedTestScene{SCENE_ID}_graph", "results_intentions_march-13-18")

_LINE = re.compile(r"\s*\[(\w+)\]\s*(.*)$")
_ARG = re.compile(r"<([^>]+)>\s*\(\s*(?:\d+\.)?(\d+)\s*\)")


# Dataset access, cached once per process
###############################################################################


@lru_cache(maxsize=1)
def name_equivalence() -> dict:
    """The simulator's name equivalences (``load_name_equivalence``), read once."""
    return vh_utils.load_name_equivalence()


@lru_cache(maxsize=1)
def _id2task() -> dict[str, str]:
    with open(os.path.join(RESOURCE_ROOT, "id2task.json")) as f:
        return json.load(f)


@lru_cache(maxsize=1)
def _task_goals() -> dict[str, Any]:
    with open(os.path.join(RESOURCE_ROOT, "task_state_LTL_formula_accurate.json")) as f:
        return json.load(f)[f"scene_{SCENE_ID}"]


def _natural_key(task_id: str) -> tuple:
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"[_]", task_id))


@lru_cache(maxsize=1)
def _task_ids() -> tuple[str, ...]:
    return tuple(sorted(_id2task(), key=_natural_key))


def task_ids() -> list[str]:
    """The 342 task ids of scene 1, in numeric order (``"7_1"`` before ``"11_1"``).

    Examples
    --------
    >>> ids = task_ids()
    >>> len(ids), ids[0] in ids
    (342, True)
    """
    return list(_task_ids())


def task_name(task_id: str) -> str:
    """The name of a task, e.g. ``"Turn on light"``.

    Examples
    --------
    >>> task_name("11_1")
    'Turn on light'
    """
    _check_task(task_id)
    return _id2task()[task_id]


def _check_task(task_id: str) -> None:
    if task_id not in _id2task():
        close = difflib.get_close_matches(str(task_id), _task_ids(), n=3)
        hint = f" (close: {', '.join(close)})" if close else ""
        raise UnknownTaskError(f"unknown VirtualHome task id {task_id!r}{hint}")


def parse_program_line(line: str) -> Action:
    """An :class:`Action` from a dataset program line such as ``[WALK] <sink> (1.247)``.

    Examples
    --------
    >>> parse_program_line("[PUTBACK] <bowl> (1.1001) <cupboard> (1.229)").script()
    '[PUTBACK] <bowl> (1001) <cupboard> (229)'
    >>> parse_program_line("[STANDUP]")
    Action(name='STANDUP', args=())
    """
    m = _LINE.match(line)
    if not m:
        raise EnvSetupError(f"not a program line: {line!r}")
    return Action(m.group(1).upper(), tuple((c, int(i)) for c, i in _ARG.findall(m.group(2))))


@dataclass(frozen=True)
class TaskData:
    """One task of the dataset: its scene, gold program and goals."""

    task_id: str
    task_name: str
    description: str
    graph: EnvironmentGraph
    final_graph: dict
    gold: tuple[Action, ...]
    node_goals: tuple[dict, ...]
    edge_goals: tuple[dict, ...]
    action_goals: tuple[str, ...]

    @cached_property
    def nodes_by_id(self) -> dict[int, Any]:
        """The scene's initial nodes by id, made once per task (read it, do not change it)."""
        return {n.id: n for n in self.graph.get_nodes()}


@cache
def _program(task_id: str) -> tuple[str, tuple[Action, ...]]:
    _check_task(task_id)
    path = os.path.join(DATASET_ROOT, "executable_programs", _RUN_DIR, f"file{task_id}.txt")
    try:
        with open(path) as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise EnvSetupError(f"VirtualHome dataset file missing: {e.filename}") from e
    description = lines[1].strip() if len(lines) > 1 else ""
    return description, tuple(parse_program_line(ln) for ln in lines if ln.startswith("["))


@lru_cache(maxsize=64)
def load_task(task_id: str) -> TaskData:
    """Load (and cache) a task; raises :class:`UnknownTaskError` for an unknown id."""
    description, gold = _program(task_id)
    path = os.path.join(DATASET_ROOT, "init_and_final_graphs", _RUN_DIR, f"file{task_id}.json")
    try:
        with open(path) as f:
            graphs = json.load(f)
    except OSError as e:
        raise EnvSetupError(f"VirtualHome dataset file missing: {e.filename}") from e
    name = _id2task()[task_id]
    nodes, edges, actions = split_goals(_task_goals()[name][task_id]["vh_goal"])
    return TaskData(task_id, name, description, EnvironmentGraph(graphs["init_graph"]),
                    graphs["final_graph"], gold, tuple(nodes), tuple(edges), tuple(actions))


def gold_program(task_id: str) -> list[Action]:
    """The dataset's gold program of a task (zero-argument actions included).

    Examples
    --------
    >>> [a.name for a in gold_program("11_1")]
    ['WALK', 'WALK', 'FIND', 'TOUCH', 'SWITCHON']
    """
    return list(_program(task_id)[1])


@lru_cache(maxsize=1)
def _vocabulary() -> tuple[tuple[str, int], ...]:
    vocab = {name: n for name, (_, n) in eval_utils.valid_actions.items()}
    for name in _GOLD_ONLY_ACTIONS:
        vocab.setdefault(name, SimAction[name].value[1])
    return tuple(vocab.items())


_GOLD_ONLY_ACTIONS = ("PLUGIN", "PLUGOUT")
"""Actions the gold programs use beyond ``eval_utils.valid_actions`` (checked by a test)."""


def action_vocabulary() -> dict[str, int]:
    """Action name -> argument count: EAI's ``valid_actions`` plus what the gold programs use.

    Examples
    --------
    >>> v = action_vocabulary()
    >>> v["PUTBACK"], v["STANDUP"], v["PLUGIN"]
    (2, 0, 1)
    """
    return dict(_vocabulary())
