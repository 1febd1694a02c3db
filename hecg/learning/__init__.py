"""Learning from what was recorded: policy parameters from the operator's decisions and
from outcomes, the error model from annotations (``hecg learn``).

:mod:`hecg.learning.decisions` finds the labelled decisions of sessions,
:mod:`hecg.learning.fit` fits the softmax's weights and temperature to them by maximum
likelihood, :mod:`hecg.learning.outcomes` learns from the episodes' outcomes,
:mod:`hecg.learning.emc_learn` corrects the error matrix's likelihood table from
annotations, :mod:`hecg.learning.belief_fit` fits the belief's calibration map
(``benchmarks/belief_calibration.py``), and :mod:`hecg.learning.cli` is the command.
"""
