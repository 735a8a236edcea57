"""What every catalogue effect declares (see :mod:`liverfx.analysis.effects`)."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from liverfx.analysis.residuals import ALPHA, UNCUT_LOADING, Phase


@dataclass(frozen=True)
class Context:
    """A fitted model's residual as the effects read it, at the fit's times (all ranks hold the same);
    ``scenario`` is the model's, at the fitted values."""

    scenario: object
    phases: tuple[Phase, ...]
    time_s: np.ndarray
    #: the controlled value of the loading at those times (mm under displacement control, N under force control)
    load: np.ndarray
    residual: np.ndarray
    #: the fitted response there (the residual is measured minus this)
    fitted: np.ndarray
    noise: float
    #: the fitted model's other history columns there (``contact_length_mm`` of a needle that cuts, ...)
    columns: dict = field(default_factory=dict)
    #: the paths of the model parameters the fit varied (the tares left out)
    parameters: tuple[str, ...] = ()
    #: the communicator the diagnosis's models run on (an effect that runs a model of its own uses it)
    comm: object = None
    #: the record's tare when the diagnosis holds it (None: fitted)
    held_tare: float | None = None

    @property
    def measured(self) -> np.ndarray:
        """The record at the fit's times (the fitted response plus the residual)."""
        return self.residual + self.fitted


@dataclass(frozen=True)
class Signature:
    """How strongly a residual shows an effect: ``score`` is the drop of the residual's sum of squares, in units
    of the noise variance, when the effect's shape is regressed on it (a likelihood-ratio statistic with
    ``dof`` degrees of freedom), ``where`` the phases that showed it, ``hints`` starting values it suggests."""

    score: float
    dof: int
    where: tuple[Phase, ...] = ()
    hints: dict = field(default_factory=dict)
    #: forward runs the signature spent (an effect whose starting values come from a model run of its own)
    forward_runs: int = 0

    @property
    def significant(self) -> bool:
        """Whether the score is above chance: chi-square with ``dof`` degrees of freedom at ``residuals.ALPHA``."""
        from scipy.stats import chi2

        return self.dof > 0 and self.score > chi2.ppf(1.0 - ALPHA, self.dof)


class Effect(abc.ABC):
    """One physical effect a base model may lack."""

    #: the catalogue name (``viscoelastic_relaxation``, ...)
    name: str
    #: one line for reports
    description: str

    @abc.abstractmethod
    def cannot_extend(self, scenario) -> str | None:
        """Why this effect cannot be added to ``scenario``'s model (None when it can): the base models it
        extends."""

    def cannot_show(self, scenario) -> str | None:
        """Why ``scenario``'s experiment cannot show this effect (None when it can: a hold for a relaxation). A
        diagnosis of several records tries the effect when one of them can."""
        return None

    @abc.abstractmethod
    def signature(self, context: Context) -> Signature:
        """The effect's shape regressed on the residual."""

    def joint_signature(self, contexts: Sequence[Context]) -> Signature:
        """The signature over the records of a diagnosis of several (one context each): by default the sum of
        each record's (independent likelihood-ratio statistics add, and so do their degrees of freedom), with the
        hints of the strongest. An effect that only shows between records overrides it."""
        signatures = [self.signature(context) for context in contexts]
        strongest = max(signatures, key=lambda s: s.score)
        return Signature(sum(s.score for s in signatures), sum(s.dof for s in signatures),
                         tuple(p for s in signatures for p in s.where), strongest.hints,
                         sum(s.forward_runs for s in signatures))

    @abc.abstractmethod
    def extend(self, scenario, hints: dict) -> tuple[object, dict]:
        """(the scenario with the effect, {parameter path: starting value} of the parameters it adds)."""

    @abc.abstractmethod
    def held_out(self, phases, step_times_s) -> list[tuple[float, float]]:
        """Time windows (inclusive) where the effect acts that the validation fit does not see; the validation
        compares the model with the record at the model's output times ``step_times_s`` inside them."""

    def base_starts(self, hints: dict) -> dict:
        """{base model path: value} to start the extended model's fit from instead of the current fit's values
        (an effect whose absence the base parameters absorbed, when its signature measured better ones); the
        workflow maps them through :meth:`carried`. None by default."""
        return {}

    def carried(self, path: str) -> str:
        """The path, in the extended model, of the base model's parameter ``path``: the same unless the effect
        replaces the law by one that nests it (its start value then comes with :meth:`extend`'s)."""
        return path


#: The deepest fraction of each ramp (or insertion's deformation) that a validation fit does not see.
DEEPEST_FRACTION = 0.3


def deepest_parts_of_ramps(phases, fraction: float = DEEPEST_FRACTION) -> list[tuple[float, float]]:
    """The last ``fraction`` of every ramp or uncut deformation: where an effect that grows with depth differs
    most from the model without it, and what a fit over the shallower part has to predict."""
    return [(p.t1_s - fraction * (p.t1_s - p.t0_s), p.t1_s) for p in phases if p.name in UNCUT_LOADING]


def alternate_steps(phases, step_times_s, names=("ramp", "hold", "unloading")) -> list[tuple[float, float]]:
    """Every second output step inside every phase named in ``names``, each as a window reaching a quarter of the
    way to its neighbours: the held-out data of an effect that acts throughout those phases at a rate the
    record has to tell (an exponential decay of any time constant), which a fit that sees the steps between has
    to predict."""
    times = np.asarray(step_times_s, dtype=float)
    windows = []
    for phase in phases:
        if phase.name not in names:
            continue
        # the step at a phase's start ends the phase before it
        inside = np.flatnonzero((times > phase.t0_s) & (times <= phase.t1_s))
        for i in inside[1::2]:
            before = times[i] - times[i - 1]  # i >= 1: every second step after the phase's first
            after = times[i + 1] - times[i] if i + 1 < times.size else before
            windows.append((float(times[i] - 0.25 * before), float(times[i] + 0.25 * after)))
    return windows


def late_halves_of_holds(phases) -> list[tuple[float, float]]:
    """The second half of every hold: where a relaxing or creeping response differs most from an elastic one,
    and what a fit over the ramps and early holds has to predict."""
    return [(p.t0_s + 0.5 * (p.t1_s - p.t0_s), p.t1_s) for p in phases if p.name == "hold"]


def regression_gain(residual: np.ndarray, base: np.ndarray, extra: np.ndarray) -> tuple[float, np.ndarray]:
    """(drop of the residual's sum of squares when the ``extra`` columns join the ``base`` columns in a linear
    least-squares fit, the coefficients of the extended fit). Columns are the arrays' second axis."""
    def fitted_ss(columns):
        coefficients, *_ = np.linalg.lstsq(columns, residual, rcond=None)
        remainder = residual - columns @ coefficients
        return float(remainder @ remainder), coefficients

    base_ss, _ = fitted_ss(base)
    extended_ss, coefficients = fitted_ss(np.column_stack([base, extra]))
    return base_ss - extended_ss, coefficients
