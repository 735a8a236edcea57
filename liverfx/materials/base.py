"""Parameters with units and valid ranges, checked when a material is built (after FEBio's material classes)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar


@dataclass(frozen=True)
class Parameter:
    """A material parameter: its name carries its unit (``C10_Pa``, ``tau_s``); ``low``/``high`` bound it."""

    name: str
    description: str
    low: float = -math.inf
    high: float = math.inf
    low_inclusive: bool = True
    high_inclusive: bool = True
    default: float | None = None

    def check(self, owner: str, value) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(f"{owner}: parameter {self.name} must be a number, got {value!r}")
        value = float(value)
        below = value < self.low or (value == self.low and not self.low_inclusive)
        above = value > self.high or (value == self.high and not self.high_inclusive)
        if not math.isfinite(value) or below or above:
            lo = "[" if self.low_inclusive else "("
            hi = "]" if self.high_inclusive else ")"
            raise ValueError(f"{owner}: parameter {self.name} = {value!r} is outside {lo}{self.low}, {self.high}{hi} "
                             f"({self.description})")
        return value


class ParametrisedMaterial:
    """Base: subclasses list ``parameters``; values are checked and stored as attributes of the same names."""

    name: ClassVar[str] = "material"
    parameters: ClassVar[tuple[Parameter, ...]] = ()

    def __init__(self, **values):
        known = {p.name: p for p in self.parameters}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"{self.name}: unknown parameter(s) {unknown}; expected {sorted(known)}")
        self.values: dict[str, float] = {}
        for parameter in self.parameters:
            if parameter.name in values:
                value = values[parameter.name]
            elif parameter.default is not None:
                value = parameter.default
            else:
                raise ValueError(f"{self.name}: missing parameter {parameter.name} ({parameter.description})")
            self.values[parameter.name] = parameter.check(self.name, value)
            setattr(self, parameter.name, self.values[parameter.name])
        self.validate()

    def validate(self) -> None:
        """Checks that involve several parameters; raise ValueError naming them."""

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v:g}" for k, v in self.values.items())
        return f"{type(self).__name__}({inner})"
