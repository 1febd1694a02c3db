"""Learning from what was recorded: policy parameters from the operator's decisions and
from outcomes, the error model from annotations (``hecg learn``).

:mod:`hecg.learning.decisions` finds the labelled decisions of sessions,
:mod:`hecg.learning.fit` fits the softmax's weights and temperature to them by maximum
likelihood, :mod:`hecg.learning.cli` is the command.
"""
