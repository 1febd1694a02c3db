"""Build a plan graph from a flat action list (a gold program or an LLM's plan).

Main edges follow the sequence. The framework then derives, per node:

- ``corr`` self-loop ``retry``: re-execute after a local rule (wait, re-initialise sensors,
  recalibrate perception), the L1 handlers of the error matrix;
- ``corr`` to a correction node: re-``WALK`` to the object (``reposition``) for actions that
  need the agent close to it, re-``FIND`` (``refind``) for manipulation; correction nodes
  return to the node they correct along a main edge;
- ``opt`` to an alternative: walk via the object's room (``reroute``) when a walk is blocked,
  or the same action on another instance of the same class (``alternative``, the rest of the
  plan then uses that instance);
- ``fb`` to the shared replanning node (L3) and the human node (L4).
"""

from __future__ import annotations

from collections.abc import Sequence

from hecg.core.environment import Action, Environment, is_room
from hecg.core.graph import (
    CORR,
    DEFAULT_EPS,
    DEFAULT_EPS_MAX,
    FB,
    HUMAN,
    HUMAN_NODE,
    MAIN,
    OPT,
    REPLAN,
    REPLAN_NODE,
    Node,
    PlanGraph,
)
from hecg.vocab import Handler

MOTION = frozenset({"WALK", "RUN"})
PERCEPTION = frozenset({"FIND", "TURNTO", "LOOKAT", "LOOKAT_SHORT", "LOOKAT_MEDIUM",
                        "LOOKAT_LONG", "WATCH", "POINTAT"})
MANIPULATION = frozenset({"GRAB", "PUTBACK", "PUTIN", "PUTOBJBACK", "DROP", "POUR", "PUTON",
                          "PUTOFF", "WIPE", "MOVE", "PUSH", "PULL"})
LOCAL_RULES = (Handler.RETRY, Handler.WAIT_RETRY, Handler.REINIT_SENSORS, Handler.RECALIBRATE)


def near_object(action: Action) -> tuple[str, int] | None:
    """The object the agent must be close to for ``action`` (the destination for puts).

    >>> near_object(Action("PUTBACK", (("cup", 7), ("table", 2)))), near_object(Action("STANDUP"))
    (('table', 2), None)
    """
    if not action.args:
        return None
    if action.name.startswith("PUT") and len(action.args) > 1:
        return action.args[-1]
    return action.args[0]


def subtask_name(action: Action) -> str:
    objs = " ".join(c for c, _ in action.args)
    return f"{action.name.lower()} {objs}".strip()


def make_node(node_id: str, action: Action, env: Environment | None, *, origin: str = "plan",
              eps: float = DEFAULT_EPS, eps_max: float = DEFAULT_EPS_MAX,
              corrects: str | None = None, index: int | None = None) -> Node:
    o_hat = env.expected_outcome(action) if env is not None else []
    return Node(node_id, action, subtask_name(action), list(o_hat), eps, eps_max, LOCAL_RULES,
                origin=origin, corrects=corrects, index=index)


def from_actions(actions: Sequence[Action], env: Environment | None = None, *, task: str = "",
                 eps: float = DEFAULT_EPS, eps_max: float = DEFAULT_EPS_MAX,
                 alternatives: bool = True, prefix: str = "n", origin: str = "plan",
                 graph: PlanGraph | None = None) -> PlanGraph:
    """A plan graph with main edges along ``actions`` and derived corr / opt / fb edges.

    Parameters
    ----------
    actions : the flat plan.
    env : answers expected outcomes, alternatives and rooms; without it nodes have no
        ``o_hat`` and no alternative-object edges.
    prefix, origin : node id prefix and origin tag (a replan splices ``r1.``-prefixed nodes
        into an existing ``graph``).

    Examples
    --------
    >>> from hecg.core.environment import Action
    >>> g = from_actions([Action("WALK", (("kitchen", 205),)), Action("GRAB", (("cup", 7),))])
    >>> [(e.kind, e.handler, e.target) for e in g.out_edges("n1")]  # doctest: +NORMALIZE_WHITESPACE
    [('corr', 'refind', 'n1.refind'), ('corr', 'reposition', 'n1.reposition'),
     ('corr', 'retry', 'n1'), ('fb', 'human', 'fb.human'), ('fb', 'replan', 'fb.replan')]
    """
    g = add_control_nodes(graph if graph is not None else PlanGraph(task))
    ids = [f"{prefix}{k}" for k in range(len(actions))]
    for k, action in enumerate(actions):
        node = make_node(ids[k], action, env, origin=origin, eps=eps, eps_max=eps_max, index=k)
        node.terminal = k == len(actions) - 1
        g.add_node(node)
    if g.root is None or g.root in (REPLAN_NODE, HUMAN_NODE):
        g.root = ids[0] if ids else None
    for k, action in enumerate(actions):
        nid = ids[k]
        nxt = ids[k + 1] if k + 1 < len(ids) else None
        if nxt is not None:
            g.add_edge(nid, nxt, MAIN)
        _add_derived(g, nid, action, nxt, env, eps, eps_max, alternatives)
    return g


def _add_derived(g: PlanGraph, nid: str, action: Action, nxt: str | None,
                 env: Environment | None, eps: float, eps_max: float, alternatives: bool) -> None:
    g.add_edge(nid, nid, CORR, Handler.RETRY)
    near = near_object(action)
    if near is not None and action.name not in MOTION and not is_room(env, near[1]):
        _correction(g, nid, Handler.REPOSITION, Action("WALK", (near,)), env, eps, eps_max)
        if action.name in MANIPULATION:
            _correction(g, nid, Handler.REFIND, Action("FIND", (action.args[0],)), env, eps,
                        eps_max)
    if action.name in MOTION and near is not None and env is not None:
        room = env.room_of(near[1])
        if room is not None and room.id != near[1]:
            _correction(g, nid, Handler.REROUTE, Action("WALK", ((room.class_name, room.id),)), env,
                        eps, eps_max, kind=OPT)
    if alternatives and env is not None and near is not None and action.args:
        obj_id = action.args[0][1]
        if not is_room(env, obj_id):
            alts = env.alternatives(obj_id)
            if alts:
                alt = alts[0]
                args = ((alt.class_name, alt.id),) + action.args[1:]
                aid = f"{nid}.alt"
                node = make_node(aid, Action(action.name, args), env, origin="alternative",
                                 eps=eps, eps_max=eps_max)
                node.terminal = nxt is None
                g.add_node(node)
                g.add_edge(nid, aid, OPT, Handler.ALTERNATIVE, substitute=((obj_id, alt.id),))
                if nxt is not None:
                    g.add_edge(aid, nxt, MAIN)
                add_fallbacks(g, aid)
                g.add_edge(aid, aid, CORR, Handler.RETRY)
    add_fallbacks(g, nid)


def _correction(g: PlanGraph, nid: str, handler: str, action: Action, env, eps, eps_max,
                kind: str = CORR) -> None:
    cid = f"{nid}.{handler}"
    g.add_node(make_node(cid, action, env, origin="correction", eps=eps, eps_max=eps_max,
                         corrects=nid))
    g.add_edge(nid, cid, kind, handler)
    g.add_edge(cid, nid, MAIN)
    g.add_edge(cid, cid, CORR, Handler.RETRY)
    add_fallbacks(g, cid)


def add_control_nodes(g: PlanGraph) -> PlanGraph:
    """Add the framework's replan and human nodes to ``g`` where missing; returns ``g``."""
    for control, kind in ((REPLAN_NODE, REPLAN), (HUMAN_NODE, HUMAN)):
        if not g.has_node(control):
            g.add_node(Node(control, None, kind, kind=kind, origin="framework"))
    return g


def add_fallbacks(g: PlanGraph, nid: str) -> None:
    """The fb edges every action node has: to L3 replanning and to an L4 human."""
    g.add_edge(nid, REPLAN_NODE, FB, Handler.REPLAN)
    g.add_edge(nid, HUMAN_NODE, FB, Handler.HUMAN)
