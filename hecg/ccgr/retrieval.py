"""Experience retrieval for an episode: the retriever of ``--retrieval`` over
``--experience``, read once per process, and the experience-informed Q and R.

The experience graph and the retrievers themselves are in :mod:`hecg.ccgr`; this module
sets them up from an episode's configuration (its ``retrieval``, ``experience`` and
``policy`` fields), for :mod:`hecg.episodes.episode` and the LLM planner alike.

Examples
--------
>>> from types import SimpleNamespace
>>> make_retriever(SimpleNamespace(retrieval="none"))
(None, None)
>>> value, risk = experience_models(PolicyParams())
>>> value.prior, value.discount, risk.scale
(5.0, 0.8, 1.0)
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from hecg.core.params import PolicyParams
from hecg.exceptions import ConfigError

RETRIEVALS = ("none", "ccgr", "flat")


def check_experience(retrieval: str, experience: str | Path | None,
                     learn: bool = False) -> str | None:
    """The one-line error, or the one note, of ``--retrieval`` over ``--experience``.

    A named experience file that does not exist is an error (a typo would otherwise run
    with nothing to retrieve), unless the run learns into it (``learn``: it starts empty).
    Retrieval with no experience file returns the note that nothing will be retrieved.

    Examples
    --------
    >>> check_experience("none", None) is None
    True
    >>> check_experience("ccgr", None)
    'note: --retrieval ccgr without --experience: there is no experience to retrieve from'
    >>> check_experience("ccgr", "nofile.json")
    Traceback (most recent call last):
    ...
    hecg.exceptions.ConfigError: --experience nofile.json does not exist
    >>> check_experience("ccgr", "nofile.json", learn=True)
    'note: --experience nofile.json does not exist yet: retrieval starts with no experience'
    """
    if retrieval == "none":
        return None
    if not experience:
        return (f"note: --retrieval {retrieval} without --experience: there is no experience "
                "to retrieve from")
    path = Path(experience)
    if path.is_dir():
        raise ConfigError(f"--experience {experience} is a folder, not an experience file")
    if not path.exists():
        if learn:
            return (f"note: --experience {experience} does not exist yet: retrieval starts "
                    "with no experience")
        raise ConfigError(f"--experience {experience} does not exist")
    return None


def make_retriever(cfg):
    """``(retriever, experience graph)`` for ``cfg.retrieval`` (``(None, None)`` for none).

    The experience file is read once per process, kind and retrieval parameters while it is
    unchanged (a bench runs thousands of episodes over one read-only snapshot). A store
    (``.sqlite``/``.db``, :mod:`hecg.ccgr.store`) is opened for reading; it counts as
    changed when its file or its write-ahead log does.
    """
    if cfg.retrieval == "none":
        return None, None
    params = cfg.policy
    path = Path(cfg.experience) if cfg.experience else None
    stamp = _stamp(path)
    weights = (params.ccgr_w_task, params.ccgr_w_obj, params.ccgr_w_act, params.ccgr_w_err,
               params.ccgr_w_prev, params.ccgr_w_pattern, params.ccgr_w_prev_err,
               params.ccgr_w_attempt)
    return _cached_retriever(cfg.retrieval, str(path) if path else None, stamp,
                             params.ccgr_pool, params.ccgr_band, weights)


def _stamp(path: Path | None) -> int | tuple[int, ...] | None:
    """What tells that the experience file changed: its modification time (a store's: of
    the file and of its write-ahead log, with their sizes)."""
    if path is None or not path.exists():
        return None
    from hecg.ccgr.store import is_store

    if not is_store(path):
        return path.stat().st_mtime_ns
    out: tuple[int, ...] = ()
    for p in (path, path.with_name(path.name + "-wal")):
        st = p.stat() if p.exists() else None
        out += (st.st_mtime_ns, st.st_size) if st is not None else (0, 0)
    return out


@lru_cache(maxsize=4)
def _cached_retriever(kind: str, path: str | None, stamp: int | tuple[int, ...] | None,
                      pool: int, band: float, weights: tuple[float, ...]):
    from hecg.ccgr import CCGR, ExperienceStore, FlatRetriever, open_experience
    from hecg.ccgr.scoring import MatchWeights

    if kind not in RETRIEVALS[1:]:
        raise ConfigError(f"unknown retrieval {kind!r}; choose from {', '.join(RETRIEVALS)}")
    xg = open_experience(path)
    if kind == "flat" and isinstance(xg, ExperienceStore):
        xg = xg.to_graph()         # the flat baseline reads every episode
    if kind == "flat":
        return FlatRetriever(xg), xg
    return CCGR(xg, pool=pool, band=band, weights=MatchWeights(*weights)), xg


def experience_models(params: PolicyParams):
    """``(value, risk)``: Q and R of ``params`` blended with what retrieval returned."""
    from hecg.ccgr import ExperienceRisk, ExperienceValue
    from hecg.core.policy import FailureRisk, ProgressValue

    return (ExperienceValue(ProgressValue(params), prior=params.evidence_prior,
                            discount=params.step_discount),
            ExperienceRisk(FailureRisk(params=params), scale=params.risk_scale,
                           prior=params.evidence_prior))


__all__ = ["RETRIEVALS", "check_experience", "make_retriever", "experience_models"]
