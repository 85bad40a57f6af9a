"""Input checks shared by every layer: numbers, vectors, counts, and the fields of settings.

Every check raises ``ValueError`` naming the field and the rule it breaks; nothing is clamped.
Settings dataclasses declare a rule per field with ``setting(default, rule)`` and call
``validate_fields(self)`` in ``__post_init__``, so that one helper checks (and normalizes, e.g.
``numpy.float64`` to ``float``) every settings field of the project.
"""

from __future__ import annotations

import math
from dataclasses import field, fields
from typing import Any, Callable

import numpy as np

Rule = Callable[[str, Any], Any]
"""A field rule: ``rule(name, value)`` returns the normalized value or raises ValueError."""

_REAL_TYPES = (int, float, np.integer, np.floating)


def real(name: str, value, *, finite: bool = True) -> float:
    """``value`` as a float (bool and strings rejected); finite unless ``finite=False``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, _REAL_TYPES):
        # Numbers wrapped in 0-d arrays or other numeric types still convert; text never does.
        if isinstance(value, (str, bytes)) or value is None:
            raise ValueError(f"{name} must be a real number, got {value!r}")
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a real number, got {value!r}") from None
    value = float(value)
    if math.isnan(value) or (finite and not math.isfinite(value)):
        raise ValueError(f"{name} must be {'finite' if finite else 'a number (not NaN)'}, got {value!r}")
    return value


def vector(name: str, values, length: int | None = None) -> tuple[float, ...]:
    """A sequence of finite reals (of ``length`` entries if given) as a tuple of floats."""
    try:
        if isinstance(values, (str, bytes)):
            raise TypeError
        items = list(values)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if length is not None and len(items) != length:
        raise ValueError(f"{name} must have length {length}, got {len(items)}")
    return tuple(real(f"{name}[{k}]", v) for k, v in enumerate(items))


def integer(name: str, value, minimum: int, maximum: int | None = None) -> int:
    """``value`` as an int in [minimum, maximum] (integral floats accepted, bool rejected)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, _REAL_TYPES) \
            or not math.isfinite(value) or int(value) != value:
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if value < minimum or (maximum is not None and value > maximum):
        bound = f"in [{minimum}, {maximum}]" if maximum is not None else f">= {minimum}"
        raise ValueError(f"{name} must be an integer {bound}, got {value!r}")
    return value


# --- rules for settings fields ------------------------------------------------------------
def number(low: float | None = None, high: float | None = None, *, low_open: bool = False,
           high_open: bool = False, finite: bool = True) -> Rule:
    """A real in [low, high] (open ends with ``low_open``/``high_open``; ``finite=False``
    admits +-inf where the bounds allow it)."""

    def check(name, value):
        if isinstance(value, (bool, np.bool_, str, bytes)) or value is None:
            raise ValueError(f"{name} must be a number, got {value!r}")
        value = real(name, value, finite=finite)
        too_low = low is not None and (value <= low if low_open else value < low)
        too_high = high is not None and (value >= high if high_open else value > high)
        if too_low or too_high:
            raise ValueError(f"{name} must be {_interval(low, high, low_open, high_open, finite)}, got {value!r}")
        return value

    return check


def _interval(low, high, low_open, high_open, finite) -> str:
    kind = "finite number" if finite else "number"
    if low == 0 and low_open and high is None:
        return f"a positive {kind}"
    if high is None:
        return f"{'>' if low_open else '>='} {low:g}"
    if low is None:
        return f"{'<' if high_open else '<='} {high:g}"
    return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def positive(finite: bool = True) -> Rule:
    """A real > 0."""
    return number(0.0, low_open=True, finite=finite)


def count(minimum: int = 0, maximum: int | None = None) -> Rule:
    """An integer in [minimum, maximum]."""
    return lambda name, value: integer(name, value, minimum, maximum)


def flag() -> Rule:
    """True or False (not a truthy string or number)."""

    def check(name, value):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{name} must be True or False, got {value!r}")
        return bool(value)

    return check


def one_of(*options) -> Rule:
    """One of ``options``."""

    def check(name, value):
        if isinstance(value, bool) or value not in options:
            raise ValueError(f"{name} must be one of {', '.join(map(repr, options))}, got {value!r}")
        return value

    return check


def optional(rule: Rule) -> Rule:
    """None, or a value that passes ``rule``."""
    return lambda name, value: None if value is None else rule(name, value)


def words() -> Rule:
    """A sequence of strings, e.g. compiler flags (one string is refused: it would split into
    characters; split it with ``shlex.split`` first)."""

    def check(name, value):
        if isinstance(value, (str, bytes)):
            raise ValueError(f"{name} must be a sequence of strings (e.g. ('-O2', '-fPIC')), got the single "
                             f"string {value!r}")
        try:
            items = tuple(value)
        except TypeError:
            raise ValueError(f"{name} must be a sequence of strings, got {value!r}") from None
        for k, item in enumerate(items):
            if not isinstance(item, str):
                raise ValueError(f"{name}[{k}] must be a string, got {item!r}")
        return items

    return check


def text() -> Rule:
    """A non-empty string."""

    def check(name, value):
        if not isinstance(value, str) or not value:
            raise ValueError(f"{name} must be a non-empty string, got {value!r}")
        return value

    return check


def setting(default, rule: Rule):
    """A dataclass field with a default and the rule ``validate_fields`` checks it by."""
    return field(default=default, metadata={"rule": rule})


def validate_fields(instance) -> None:
    """Check every field of a (frozen) settings dataclass that carries a rule; store the
    normalized values. Call it from ``__post_init__``."""
    for f in fields(instance):
        rule = f.metadata.get("rule")
        if rule is not None:
            object.__setattr__(instance, f.name, rule(f.name, getattr(instance, f.name)))
