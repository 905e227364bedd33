"""Checks of an algorithm's options where they are read, so that a wrong value is refused in
one line naming the option, before anything is compiled.

An option that reaches a compiled program unchecked fails there with an XLA message that names
neither the option nor the algorithm (``F="big"``), or runs with a value its formula does not
allow (``tc_ratio = 5`` puts the stage switch after the last generation). Each parameter set
declares its rules next to its fields (:data:`uavjax.engine.constraints.PPS_RULES`, the
mutation's in :mod:`uavjax.algorithms.uav_variation`) and calls :func:`check`;
:func:`uavjax.engine.registry.build` adds the algorithm's name to the message.

A traced value passes unchecked: some fields are documented as traceable (a sweep over ``F``
under ``vmap``), and a tracer has no value to check.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

import jax
import numpy as np

__all__ = ["OptionError", "Rule", "real", "integer", "flag", "choice", "check"]


class OptionError(ValueError):
    """An algorithm option with a value its rule refuses."""


def _concrete(value):
    """``value`` as a Python scalar, ``None`` for a tracer (unchecked), or the value itself if
    it is no scalar (the caller's rule then refuses it)."""
    if isinstance(value, jax.core.Tracer):
        return None
    if isinstance(value, (np.ndarray, jax.Array, np.generic)):
        arr = np.asarray(value)
        return arr.item() if arr.shape == () else value
    return value


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


class Rule:
    """One option's rule: ``rule(name, value)`` raises :class:`OptionError` or returns."""

    def __init__(self, test, wants: str):
        self.test = test
        self.wants = wants

    def __call__(self, name: str, value) -> None:
        v = _concrete(value)
        if v is None and value is not None:
            return  # traced
        if isinstance(v, float) and math.isfinite(v) and abs(v) > F32_MAX:
            raise OptionError(f"option {name}: {value!r} is beyond float32's range ({F32_MAX:.3g}), "
                              "so the compiled program would hold inf")
        if not self.test(v):
            raise OptionError(f"option {name}: must be {self.wants}, got {value!r}")


def _interval(lo, hi, lo_open, hi_open) -> str:
    if lo is None and hi is None:
        return "a number finite in float32"
    if hi is None:
        return f"a number {'>' if lo_open else '>='} {lo:g}"
    if lo is None:
        return f"a number {'<' if hi_open else '<='} {hi:g}"
    return f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def _inside(v, lo, hi, lo_open, hi_open) -> bool:
    if lo is not None and (v <= lo if lo_open else v < lo):
        return False
    return not (hi is not None and (v >= hi if hi_open else v > hi))


#: The largest float32: an option beyond it becomes inf in the compiled program.
F32_MAX = float(np.finfo(np.float32).max)


def real(lo=None, hi=None, *, lo_open=False, hi_open=False, optional=False) -> Rule:
    """A real number in the interval, finite in float32 (``optional``: or ``None``)."""
    def test(v):
        if v is None:
            return optional
        return (_is_number(v) and math.isfinite(v) and abs(v) <= F32_MAX
                and _inside(v, lo, hi, lo_open, hi_open))
    wants = _interval(lo, hi, lo_open, hi_open) + (" or None" if optional else "")
    return Rule(test, wants)


def integer(lo=None, hi=None, *, optional=False) -> Rule:
    """A whole number (an int, or a float with no fraction) in ``[lo, hi]``."""
    def test(v):
        if v is None:
            return optional
        return (_is_number(v) and math.isfinite(v) and float(v).is_integer()
                and _inside(v, lo, hi, False, False))
    wants = ("an integer" + (f" >= {lo}" if lo is not None and hi is None else "")
             + (f" in [{lo}, {hi}]" if lo is not None and hi is not None else "")
             + (" or None" if optional else ""))
    return Rule(test, wants)


def flag() -> Rule:
    """``True`` or ``False`` (a NumPy or JAX boolean scalar too)."""
    return Rule(lambda v: isinstance(v, (bool, np.bool_)), "True or False")


def choice(*values: str) -> Rule:
    """One of the given strings."""
    return Rule(lambda v: isinstance(v, str) and v in values,
                "one of " + ", ".join(repr(s) for s in values))


def check(values: Mapping, rules: Mapping[str, Rule]) -> None:
    """Applies ``rules[name]`` to each ``values[name]`` that has a rule."""
    for name, value in values.items():
        if name in rules:
            rules[name](name, value)
