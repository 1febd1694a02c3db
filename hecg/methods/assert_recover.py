"""``assert_recover``: assertions and recovery actions as in ProgPrompt (Singh et al. 2023).

Singh, I. et al., "ProgPrompt: Generating Situated Robot Task Plans using Large Language
Models", ICRA 2023. The plan is a program whose steps carry assertions on the environment
state (``assert('close' to 'mug') else: find('mug')``); a failed assertion runs its recovery
action before the step, and the program goes on whatever the step's outcome.

Kept: before each action its preconditions are asserted on the observed state (close to the
object, holding it, the container open, ...: the environment's ``preconditions``, each with
the action that establishes it, checked with ``holds``); a failed assertion runs that
precondition's recovery action, then the action (once, without asserting again); an action
that still fails is passed over and the program goes on. No replanning, no human.

Replaced: the language model that writes the assertions into the program by the
environment's own preconditions of each action (the same for every plan source), and the
program's interpreter by the executor (the recovery actions are correction nodes in front
of the action, so the step records show them).

Examples
--------
>>> from hecg.core.environment import Action
>>> from hecg.core.graph import Node
>>> from hecg.envs.virtualhome import VirtualHomeEnv
>>> env = VirtualHomeEnv("11_1")
>>> m = AssertRecover()
>>> [(c.describe(), a.script()) for c, a in m.check(Node("n", Action("SWITCHON",
...     (("light", 245),))), env)]
[('CLOSE(65, 245)', '[WALK] <light> (245)')]
"""

from __future__ import annotations

from typing import Any

from hecg.core.method import Method, MethodSpec
from hecg.methods.rules import decide_by, is_main, next_step


class AssertRecover(Method):
    """Assert each action's preconditions, recover the failed ones first, never replan."""

    name = "assert_recover"
    asserts = True
    local_rules = False
    no_edge_note = "the program's last action failed"

    def check(self, node, env: Any) -> list:
        """The preconditions of ``node``'s action that do not hold on the observed state, with
        their recovery actions (an environment without ``preconditions`` asserts nothing;
        one whose sensors cannot tell, ``holds`` ``None``, is not asserted against)."""
        if node.action is None:
            return []
        if env is not self._env:        # the environment's hook, asked once per environment
            self._env, self._pre = env, getattr(env, "preconditions", None)
        if self._pre is None:
            return []
        holds = env.holds
        failed = []
        for pair in self._pre(node.action):
            if holds(pair[0]) is False:
                failed.append(pair)
        return failed

    def decide(self, ctx, edges, force_fallback=False):
        eps, _ = self.thresholds(ctx.node)
        if ctx.e <= eps:
            return next_step(edges)
        return decide_by(edges, _PASS_OVER, _WHY_NOT)

    _env: Any = None
    _pre: Any = None


_PASS_OVER = ((is_main, "the action failed: passed over, the program goes on"),)
_WHY_NOT = {"corr": "no recovery after an action: assertions come before it",
            "opt": "no recovery after an action: assertions come before it",
            "fb": "no replanning, no human: the program goes on"}

__all__ = ["AssertRecover", "MethodSpec"]
