"""Random numbers made on first use: an object that may never draw makes no generator."""

from __future__ import annotations

import random


class LazyRandom:
    """A ``random.Random`` attribute, seeded by its owner's ``_rng_seed`` when first read;
    it can be set (a given or restored generator), and a set one is kept.

    Examples
    --------
    >>> class Dice:
    ...     rng = LazyRandom()
    ...     def __init__(self, seed):
    ...         self._rng, self._rng_seed = None, seed
    >>> d = Dice("1:11_1")
    >>> d._rng is None
    True
    >>> d.rng.random() == random.Random("1:11_1").random()
    True
    """

    def __set_name__(self, owner, name: str) -> None:
        self.slot = f"_{name}"

    def __get__(self, obj, owner=None) -> random.Random:
        if obj is None:
            return self
        rng = getattr(obj, self.slot)
        if rng is None:
            rng = random.Random(obj._rng_seed)
            setattr(obj, self.slot, rng)
        return rng

    def __set__(self, obj, value: random.Random) -> None:
        setattr(obj, self.slot, value)


__all__ = ["LazyRandom"]
