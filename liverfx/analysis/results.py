"""What an analysis returns: fitted parameters (value, standard error, unit), measured quantities (value, unit)
and notes, as a readable table (:meth:`FitResult.report`) or plain data (:meth:`FitResult.as_dict`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Parameter:
    """A fitted value with its standard error (NaN when the data could not determine it)."""

    value: float
    stderr: float
    unit: str


@dataclass(frozen=True)
class FitResult:
    """``parameters``: fitted, with standard errors; ``measured``: read off the record, name -> (value, unit)."""

    title: str
    parameters: dict[str, Parameter]
    measured: dict[str, tuple[float, str]] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def value(self, name: str) -> float:
        """The value of a parameter or a measured quantity."""
        if name in self.parameters:
            return self.parameters[name].value
        if name in self.measured:
            return self.measured[name][0]
        raise KeyError(f"{self.title}: no parameter or measured quantity {name!r}")

    def report(self) -> str:
        lines = [self.title]
        if self.parameters:
            lines.append(f"  {'parameter':<24}{'value':>14}{'stderr':>12}  unit")
            lines += [f"  {name:<24}{p.value:>14.6g}{p.stderr:>12.3g}  {p.unit}"
                      for name, p in self.parameters.items()]
        if self.measured:
            lines.append(f"  {'measured':<24}{'value':>14}")
            lines += [f"  {name:<24}{value:>14.6g}  {unit}" for name, (value, unit) in self.measured.items()]
        lines += [f"  note: {note}" for note in self.notes]
        return "\n".join(lines)

    def as_dict(self) -> dict:
        """Plain data for JSON: NaN (undetermined) becomes None."""
        return {"title": self.title,
                "parameters": {name: {"value": _plain(p.value), "stderr": _plain(p.stderr), "unit": p.unit}
                               for name, p in self.parameters.items()},
                "measured": {name: {"value": _plain(value), "unit": unit}
                             for name, (value, unit) in self.measured.items()},
                "notes": list(self.notes)}


def _plain(x: float) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x
