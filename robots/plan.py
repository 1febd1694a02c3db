"""The plan graphs of the tabletop tasks (paper section 3.3, the mug example).

Each pick of an object is ``MOVE_TO -> GRASP -> LIFT`` on main edges (``-> PLACE`` for
the placing tasks). Around the grasp, the three recoveries of the paper's mug example:

- ``corr`` (L1) ``reposition``: ``GRASP_OFFSET``, a grasp at the best of the candidate
  offsets and orientations around the uncertain estimate (:func:`grasp_offsets`); its own
  ``retry`` tries the next candidate once a failed grasp has ruled positions out;
- ``opt`` (L2) ``reposition``: ``REPOSITION_GRIPPER`` (look from above with the wrist
  camera), then the direct grasp again;
- ``fb`` ``clear``: ``CLEAR_OBSTACLE`` (push the surrounding objects aside, look again),
  then the direct grasp again;

and the framework's fallbacks to replanning (L3) and a human (L4). A blocked move has an
``opt`` ``reroute`` (``MOVE_OVER``, a path over the obstacle); a lift or place that lost
the object has a ``corr`` ``retry`` that grasps it again.

Edge costs count the actions a recovery adds before the plan is back where it failed:
0.4 per action (the framework's cost of one repositioning step).

Examples
--------
>>> from robots.env import TabletopEnv
>>> env = TabletopEnv("occluded_mug", seed=0)
>>> g = tabletop_plan(env)
>>> [(e.kind, e.handler, e.target) for e in g.out_edges("grasp_mug")]  # doctest: +NORMALIZE_WHITESPACE
[('main', '', 'lift_mug'), ('opt', 'reposition', 'grasp_mug.look'),
 ('corr', 'reposition', 'grasp_mug.offset'), ('corr', 'retry', 'grasp_mug'),
 ('fb', 'clear', 'grasp_mug.clear'), ('fb', 'human', 'fb.human'),
 ('fb', 'replan', 'fb.replan')]
>>> env.close()
"""

from __future__ import annotations

from hecg.core.build import add_control_nodes, add_fallbacks
from hecg.core.environment import Action
from hecg.core.graph import (
    CORR,
    DEFAULT_EPS_MAX,
    FB,
    MAIN,
    OPT,
    Node,
    PlanGraph,
)
from hecg.vocab import Handler

STEP_COST = 0.4
# a placed object may end up anywhere on the table (one metre: 40 tolerances) and still be
# put right locally, by grasping it again
EPS_MAX = {"PLACE": 4.0}


def _node(g: PlanGraph, env, nid: str, action: Action, *, origin: str = "plan",
          corrects: str | None = None, index: int | None = None, terminal: bool = False) -> str:
    g.add_node(Node(nid, action, f"{action.name.lower()} {action.args[0][0]}",
                    env.expected_outcome(action), eps_max=EPS_MAX.get(action.name, DEFAULT_EPS_MAX),
                    rules=(Handler.RETRY, Handler.REINIT_SENSORS), origin=origin,
                    corrects=corrects, index=index, terminal=terminal))
    return nid


def _pick(g: PlanGraph, env, obj: tuple[str, int], nxt_after_lift: str | None, k: int,
          last: bool) -> int:
    """Add the MOVE_TO / GRASP / LIFT nodes of one object; returns the next index."""
    name = obj[0]
    move, grasp, lift = f"move_{name}", f"grasp_{name}", f"lift_{name}"
    _node(g, env, move, Action("MOVE_TO", (obj,)), index=k)
    _node(g, env, grasp, Action("GRASP", (obj,)), index=k + 1)
    _node(g, env, lift, Action("LIFT", (obj,)), index=k + 2,
          terminal=last and nxt_after_lift is None)
    g.add_edge(move, grasp, MAIN)
    g.add_edge(move, move, CORR, Handler.RETRY)
    _node(g, env, f"{move}.reroute", Action("MOVE_OVER", (obj,)), origin="correction",
          corrects=move)
    g.add_edge(move, f"{move}.reroute", OPT, Handler.REROUTE, cost=STEP_COST)
    g.add_edge(f"{move}.reroute", grasp, MAIN)
    g.add_edge(f"{move}.reroute", f"{move}.reroute", CORR, Handler.RETRY)
    add_fallbacks(g, f"{move}.reroute")
    add_fallbacks(g, move)

    offset, look, clear = f"{grasp}.offset", f"{grasp}.look", f"{grasp}.clear"
    _node(g, env, offset, Action("GRASP_OFFSET", (obj,)), origin="correction", corrects=grasp)
    _node(g, env, look, Action("REPOSITION_GRIPPER", (obj,)), origin="correction",
          corrects=grasp)
    _node(g, env, clear, Action("CLEAR_OBSTACLE", (obj,)), origin="correction", corrects=grasp)
    for src in (grasp, offset):
        g.add_edge(src, lift, MAIN)
        g.add_edge(src, look, OPT, Handler.REPOSITION, cost=2 * STEP_COST)
        g.add_edge(src, clear, FB, Handler.CLEAR, cost=2 * STEP_COST)
        add_fallbacks(g, src)
    g.add_edge(grasp, grasp, CORR, Handler.RETRY)
    g.add_edge(grasp, offset, CORR, Handler.REPOSITION, cost=STEP_COST)
    g.add_edge(offset, offset, CORR, Handler.RETRY)
    for src in (look, clear):
        g.add_edge(src, grasp, MAIN)
        g.add_edge(src, src, CORR, Handler.RETRY)
        add_fallbacks(g, src)

    if nxt_after_lift is not None:
        g.add_edge(lift, nxt_after_lift, MAIN)
    _regrasp(g, env, lift, obj)
    return k + 3


def _regrasp(g: PlanGraph, env, nid: str, obj: tuple[str, int], relift: bool = False) -> None:
    """A lift or place that lost the object: grasp it again (and lift) and come back."""
    g.add_edge(nid, nid, CORR, Handler.REINIT_SENSORS)
    re = f"{nid}.regrasp"
    _node(g, env, re, Action("GRASP_OFFSET", (obj,)), origin="correction", corrects=nid)
    chain = [re]
    if relift:
        _node(g, env, f"{nid}.relift", Action("LIFT", (obj,)), origin="correction",
              corrects=nid)
        chain.append(f"{nid}.relift")
    g.add_edge(nid, re, CORR, Handler.RETRY, cost=STEP_COST * len(chain))
    for a, b in zip(chain, chain[1:] + [nid], strict=True):
        g.add_edge(a, b, MAIN)
        g.add_edge(a, a, CORR, Handler.RETRY)
        add_fallbacks(g, a)
    add_fallbacks(g, nid)


def tabletop_plan(env) -> PlanGraph:
    """The plan graph of ``env``'s task (see the module text)."""
    g = add_control_nodes(PlanGraph(f"{env.task_id} {env.task_name}"))
    actions = env.plan_actions()
    picks = [a for a in actions if a.name == "MOVE_TO"]
    places = {a.args[0][1]: a for a in actions if a.name == "PLACE"}
    k, links = 0, []
    for i, mv in enumerate(picks):
        obj = mv.args[0]
        last = i == len(picks) - 1
        place = places.get(obj[1])
        pid = f"place_{obj[0]}" if place is not None else None
        nxt_move = f"move_{picks[i + 1].args[0][0]}" if not last else None
        if place is not None:
            _node(g, env, pid, place, index=k + 3, terminal=last)
        k = _pick(g, env, obj, pid, k, last)
        if nxt_move:      # linked once the next object's nodes exist
            links.append((pid or f"lift_{obj[0]}", nxt_move))
        if place is not None:
            k += 1
            _regrasp(g, env, pid, obj, relift=True)
    for a, b in links:
        g.add_edge(a, b, MAIN)
    g.root = f"move_{picks[0].args[0][0]}"
    return g


class TabletopPlanner:
    """The plan source of the tabletop: its task's nominal program, and a task-level
    replanner for L3.

    ``replan`` re-approaches the object the failed step was about, then goes on with the
    rest of the nominal program from that step: after a failed move, a path over the
    obstacle (``MOVE_OVER``) in its place; after a failed grasp, a look from above
    (``REPOSITION_GRIPPER``) and a move to the object again; after a lift or a place that
    lost the object, the look, the move and a grasp again. Actions the request rejects are
    left out; nothing left is no plan (the executor goes on to a human).

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> mug = ("mug", 10)
    >>> program = [Action("MOVE_TO", (mug,)), Action("GRASP", (mug,)), Action("LIFT", (mug,))]
    >>> request = SimpleNamespace(remaining=lambda: program[2:], rejected=[])
    >>> [a.name for a in TabletopPlanner(program).replan(request)[0]]
    ['REPOSITION_GRIPPER', 'MOVE_TO', 'GRASP_OFFSET', 'LIFT']
    """

    def __init__(self, program: list[Action]):
        self.program = list(program)

    def plan(self) -> list[Action]:
        return list(self.program)

    def replan(self, request):
        rejected = set(request.rejected)
        rest = [a for a in request.remaining() if a.script() not in rejected]
        if not rest:
            return [], []
        first = rest[0]
        obj = first.args[0]
        if first.name in ("MOVE_TO", "MOVE_OVER"):
            prefix, rest = [Action("MOVE_OVER", (obj,))], rest[1:]
        elif first.name in ("GRASP", "GRASP_OFFSET"):
            prefix, rest = [Action("REPOSITION_GRIPPER", (obj,)), Action("MOVE_TO", (obj,))], \
                [Action("GRASP_OFFSET", (obj,)), *rest[1:]]
        else:   # the object was lost on the way: find it, grasp it again
            prefix = [Action("REPOSITION_GRIPPER", (obj,)), Action("MOVE_TO", (obj,)),
                      Action("GRASP_OFFSET", (obj,))]
        plan = [a for a in prefix if a.script() not in rejected] + rest
        return plan, []
