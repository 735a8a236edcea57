"""Checks of the fields of frozen settings dataclasses, called from their ``__post_init__``: a bad value raises a
ValueError naming the class, the field and the value; a good number is stored as a float or int."""

from __future__ import annotations

import math
from numbers import Integral, Real


def reject(settings, name: str, requirement: str):
    raise ValueError(f"{type(settings).__name__}: {name} must be {requirement}, got {getattr(settings, name)!r}")


def check_real(settings, name: str, *, positive: bool = False, minimum: float | None = None,
               optional: bool = False) -> None:
    """A finite real, > 0 with ``positive``, >= ``minimum`` when given; None too when ``optional``."""
    value = getattr(settings, name)
    if value is None and optional:
        return
    ok = isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (not positive or value > 0) and (minimum is None or value >= minimum)
    if not ok:
        requirement = "a positive number" if positive else (
            "a finite number" if minimum is None else f"a number >= {minimum:g}")
        reject(settings, name, requirement + (" or None" if optional else ""))
    object.__setattr__(settings, name, float(value))


def check_integer(settings, name: str, *, minimum: int, optional: bool = False) -> None:
    """An integer >= ``minimum``; None too when ``optional``."""
    value = getattr(settings, name)
    if value is None and optional:
        return
    if not (isinstance(value, Integral) and not isinstance(value, bool) and value >= minimum):
        reject(settings, name, f"an integer >= {minimum}" + (" or None" if optional else ""))
    object.__setattr__(settings, name, int(value))


def check_choice(settings, name: str, choices: tuple) -> None:
    if getattr(settings, name) not in choices:
        reject(settings, name, f"one of {choices}")


def check_names(settings, name: str, *, optional: bool = False) -> None:
    """A non-empty sequence of non-empty strings (stored as a tuple); None too when ``optional``."""
    value = getattr(settings, name)
    if value is None and optional:
        return
    names = tuple(value) if isinstance(value, (list, tuple)) else ()
    if not names or not all(isinstance(v, str) and v for v in names):
        reject(settings, name, "a non-empty list of group names" + (" or None" if optional else ""))
    object.__setattr__(settings, name, names)
