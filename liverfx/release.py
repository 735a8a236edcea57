"""The crack loop's decisions: which trial releases are worth solving, how finely a release path and the steps
before the first rupture are resolved, and what the trials showed.

The driver (:class:`liverfx.drivers.insertion.ContactInsertion`) solves the release paths; a
:class:`ReleaseController` tells it what to solve and remembers the outcome. Each trial release is first solved
in one substep (the *estimate* of the energy it frees); its full relaxation path is solved only when the estimate,
calibrated against the trials solved both ways, may pay for the fracture energy (see :mod:`liverfx.fracture`).
A trial whose estimate is expected to pass the prescreen (after a release accepted in the same step, while the
releases before it say so; before one, where the ratio's trend reaches the threshold) is solved as a path at once.
The release ratio (energy available / cost of the next release) of the trials gives the trend that skips hopeless
trials before the first rupture and splits the steps near it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from liverfx._settings import check_integer, check_real

#: Once calibrated, a trial's full relaxation path is solved when the calibrated estimate (plus the surplus)
#: reaches this share of the cost, or 1 - CALIBRATION_SPREAD_FACTOR x the spread of the calibration's ratios
#: ((largest - smallest) / largest) where that is higher: the margin covers a path that frees more, relative to
#: its estimate, than any before it, and is made as wide as five times the ratios' own scatter. Measured on the
#: node-release demo: ratios 1.0050 to 1.0059 before rupture, so paths are solved from 0.9954 of the cost, not 0.9.
CALIBRATED_PRESCREEN = 0.9
CALIBRATION_SPREAD_FACTOR = 5.0
#: Trials solved both ways before the estimate's calibration is used.
CALIBRATION_TRIALS = 3
#: A prescreened release path is first solved with this many substeps; when it disagrees with one trapezoid over
#: the same path (the value a one-substep solve to its end gives) by more than 15 x RELEASE_PATH_TOLERANCE x cost
#: (its own error, by Richardson, above the tolerance) it is solved again with twice as many, and so on up to
#: ``release_substeps`` (see ReleaseController.keeps_path). Measured: the axisymmetric demo's estimate is within
#: 1 % of the 16-substep path, the plane slit's 30-40 % above it (which keeps the plane case at its finest).
COARSE_RELEASE_SUBSTEPS = 4
RELEASE_PATH_TOLERANCE = 2e-3


@dataclass(frozen=True)
class ReleaseSettings:
    """How the crack loop works.

    ``release_fraction``: a release path's duration as a share of the step before it (the law's rate terms see
    a short, nearly instantaneous release); ``release_substeps``: substeps of a full release path;
    ``release_prescreen``: a full path is solved when the one-substep estimate (plus the surplus) reaches this
    share of the cost, 0 solves every trial in full; ``max_releases_per_step``; ``ratio_step``: before the first
    rupture a step is split so that the release ratio grows by at most this much per substep, in at most
    ``max_ratio_substeps`` substeps."""

    release_fraction: float = 1e-3
    release_substeps: int = 16
    release_prescreen: float = 0.5
    max_releases_per_step: int = 1000
    ratio_step: float = 0.01
    max_ratio_substeps: int = 16

    def __post_init__(self):
        check_real(self, "release_fraction", positive=True)
        check_integer(self, "release_substeps", minimum=1)
        check_real(self, "release_prescreen", minimum=0.0)
        check_integer(self, "max_releases_per_step", minimum=1)
        check_real(self, "ratio_step", positive=True)
        check_integer(self, "max_ratio_substeps", minimum=1)


@dataclass(frozen=True)
class TrialRelease:
    """The energies of a trial release (whole body, N mm): freed by it, available for fracture (freed plus the
    surplus of earlier releases) and its cost, J x the area it adds."""

    freed_Nmm: float
    available_Nmm: float
    cost_Nmm: float

    @property
    def ratio(self) -> float:
        """available / cost, 0 before any trial."""
        return self.available_Nmm / self.cost_Nmm if self.cost_Nmm > 0 else 0.0


NO_TRIAL = TrialRelease(0.0, 0.0, 0.0)


@dataclass
class TrialRecord:
    """One prescreened trial: its one-substep estimate and, when its full path was solved, the energy that path
    freed, one trapezoid over that path (:meth:`ReleaseController.keeps_path`) and its substeps. A path solved
    without an estimate (``estimated`` False) has that trapezoid as its estimate: the value the estimate, a
    one-substep solve to the same end, approximates."""

    time_s: float
    estimate_Nmm: float
    cost_Nmm: float
    freed_Nmm: float | None = None
    substeps: int | None = None
    estimated: bool = True
    one_trapezoid_Nmm: float | None = None


class ReleaseController:
    """The crack loop's decisions and its memory of the trials (see the module docstring)."""

    def __init__(self, settings: ReleaseSettings | None = None):
        self.settings = settings if settings is not None else ReleaseSettings()
        self.reset()

    def reset(self) -> None:
        """No trials remembered."""
        #: every prescreened trial, in order
        self.trial_log: list[TrialRecord] = []
        #: the last trial: the estimate of a prescreen or the solved path of a decision
        self.last_trial = NO_TRIAL
        self._trial_is_new = False
        self._ratio_history: list[tuple[float, float]] = []
        self._steps_since_trial = 0
        #: energies freed by the releases accepted in the current step's crack loop
        self._freed_this_step: list[float] = []

    def checkpoint_state(self) -> dict:
        """The trials remembered (JSON), for :meth:`restore_checkpoint_state`."""
        return {"trial_log": [dataclasses.asdict(t) for t in self.trial_log],
                "last_trial": dataclasses.asdict(self.last_trial), "trial_is_new": self._trial_is_new,
                "ratio_history": [list(pair) for pair in self._ratio_history],
                "steps_since_trial": self._steps_since_trial}

    def restore_checkpoint_state(self, state: dict) -> None:
        self.trial_log = [TrialRecord(**t) for t in state["trial_log"]]
        self.last_trial = TrialRelease(**state["last_trial"])
        self._trial_is_new = bool(state["trial_is_new"])
        self._ratio_history = [(float(t), float(r)) for t, r in state["ratio_history"]]
        self._steps_since_trial = int(state["steps_since_trial"])
        self._freed_this_step = []  # checkpoints are taken between steps

    @property
    def prescreens(self) -> bool:
        """Whether a trial is estimated in one substep before its full path is solved."""
        return self.settings.release_prescreen > 0

    def release_duration_s(self, step_dt_s: float) -> float:
        """How long a release path takes after a step of ``step_dt_s``."""
        return self.settings.release_fraction * max(step_dt_s, 1e-12)

    # -- before a trial ------------------------------------------------------------------------------------------
    def skip_trial(self, time_s: float, released_nodes: int) -> bool:
        """Before the first rupture, a trial release is solved only when the release ratio predicted at
        ``time_s`` (its trend over the last two trials) has closed at least half the gap between the last trial's
        ratio and the share at which a path is solved (:meth:`_path_share`): far from rupture the trials are
        sparse, near it every step is tried. Every fourth step is tried regardless, to keep the trend fresh. After
        rupture every step is tried. Called once per trial."""
        if released_nodes > 0 or len(self._ratio_history) < 2:
            return False
        self._steps_since_trial += 1
        if self._steps_since_trial >= 4:
            return False
        last = self._ratio_history[-1][1]
        return self._predicted_ratio(time_s) < last + 0.5 * (self._path_share() - last)

    def _predicted_ratio(self, time_s: float) -> float:
        """The release ratio at ``time_s`` extrapolated from the last two trials (never falling); needs two."""
        (t0, r0), (t1, r1) = self._ratio_history[-2:]
        return r1 + max(r1 - r0, 0.0) / max(t1 - t0, 1e-300) * (time_s - t1)

    def _path_share(self) -> float:
        """The share of the cost that the (calibrated) estimate plus the surplus must reach for a path to be
        solved (:meth:`estimate_may_pay`): ``release_prescreen`` before the calibration, then
        ``CALIBRATED_PRESCREEN`` or the calibration's spread (see there)."""
        ratios = self._calibration_ratios()
        if ratios is None:
            return self.settings.release_prescreen
        spread = (max(ratios) - min(ratios)) / max(ratios)
        return max(CALIBRATED_PRESCREEN, 1.0 - CALIBRATION_SPREAD_FACTOR * spread)

    def estimate_needed(self, time_s: float, surplus_Nmm: float, cost_Nmm: float) -> bool:
        """Whether the next trial should be screened by an estimate: not when the estimate is expected to pass
        the prescreen, for then the path is solved anyway. Expected, after releases were accepted earlier in this
        step's crack loop, when their freed energies, extrapolated to the next one, with ``surplus_Nmm`` reach
        :meth:`_path_share` of ``cost_Nmm`` (measured on the default demo, the freed energy of the rupture's
        releases changes by at most 0.27 of the cost from one to the next); before one, when the release ratio's
        trend reaches that share at ``time_s``. A wrong expectation costs a path where an estimate would have
        ended the trial; the decisions are the path's either way."""
        freed = self._freed_this_step
        if freed:
            predicted = freed[-1] + (freed[-1] - freed[-2] if len(freed) > 1 else 0.0)
            return max(predicted, 0.0) + surplus_Nmm < self._path_share() * cost_Nmm
        if len(self._ratio_history) < 2:
            return True
        return self._predicted_ratio(time_s) < self._path_share()

    def estimate_may_pay(self, time_s: float, estimate_Nmm: float, surplus_Nmm: float, cost_Nmm: float) -> bool:
        """Record a trial's one-substep estimate; whether its full path should be solved."""
        calibration = self._estimate_calibration()
        self._set_last_trial(TrialRelease(estimate_Nmm, (calibration or 1.0) * estimate_Nmm + surplus_Nmm, cost_Nmm))
        self.trial_log.append(TrialRecord(time_s, estimate_Nmm, cost_Nmm))
        return (calibration or 1.0) * estimate_Nmm + surplus_Nmm >= self._path_share() * cost_Nmm

    def _calibration_ratios(self) -> list[float] | None:
        """The ratios (path value / one-substep estimate) of the freed energy over the trials solved both ways,
        or None before ``CALIBRATION_TRIALS`` of them."""
        ratios = [t.freed_Nmm / t.estimate_Nmm for t in self.trial_log
                  if t.freed_Nmm is not None and t.estimate_Nmm > 0.05 * t.cost_Nmm]
        return ratios if len(ratios) >= CALIBRATION_TRIALS else None

    def _estimate_calibration(self) -> float | None:
        """The largest of :meth:`_calibration_ratios`, or None before there are enough. How good the estimate is
        depends on the problem (measured: within 1 % for the axisymmetric demo, 30-40 % high for the plane slit),
        so it is calibrated as the run goes; taking the largest ratio seen errs towards solving a path that does
        not pay rather than missing one that would."""
        ratios = self._calibration_ratios()
        return max(ratios) if ratios else None

    # -- the release path ----------------------------------------------------------------------------------------
    def path_substeps(self) -> tuple[int, ...]:
        """The substeps of the release path's solves, in order, until one is kept (see :meth:`keeps_path`): when
        prescreening ``COARSE_RELEASE_SUBSTEPS``, twice that and so on below ``release_substeps``, then
        ``release_substeps``."""
        full = self.settings.release_substeps
        levels, substeps = [], COARSE_RELEASE_SUBSTEPS
        while self.prescreens and substeps < full:
            levels.append(substeps)
            substeps *= 2
        return (*levels, full)

    def keeps_path(self, substeps: int, freed_Nmm: float, reference_Nmm: float, reference_substeps: int,
                   cost_Nmm: float) -> bool:
        """Whether a path solved in ``substeps`` is accurate enough: the full path always; a coarser one when it
        agrees with ``reference_Nmm``, the same energy in ``reference_substeps`` (the previous level, or for the
        first one trapezoid over the same path,
        :meth:`liverfx.energy.EnergyLedger.path_one_trapezoid_release_energy_Nmm`), to (k^2 - 1) x
        ``RELEASE_PATH_TOLERANCE`` x ``cost_Nmm`` with k = substeps / reference_substeps: by Richardson, the
        trapezoidal error of the finer is about |I_fine - I_coarse| / (k^2 - 1)."""
        if substeps == self.settings.release_substeps:
            return True
        factor = (substeps / reference_substeps) ** 2 - 1.0
        return abs(freed_Nmm - reference_Nmm) <= factor * RELEASE_PATH_TOLERANCE * cost_Nmm

    def record_path(self, time_s: float, freed_Nmm: float, substeps: int, *, estimated: bool,
                    one_trapezoid_Nmm: float, cost_Nmm: float) -> None:
        """A trial's full path was solved: it freed ``freed_Nmm`` in ``substeps``. ``estimated``: the trial's
        estimate was solved first (its record is completed); otherwise a record is added with the path's one
        trapezoid as its estimate."""
        if not self.prescreens:
            return
        if not estimated:
            self.trial_log.append(TrialRecord(time_s, one_trapezoid_Nmm, cost_Nmm, estimated=False))
        trial = self.trial_log[-1]
        trial.freed_Nmm, trial.substeps, trial.one_trapezoid_Nmm = freed_Nmm, substeps, one_trapezoid_Nmm

    def record_release(self, freed_Nmm: float) -> None:
        """A release that freed ``freed_Nmm`` was accepted in the current step (see :meth:`estimate_needed`)."""
        self._freed_this_step.append(float(freed_Nmm))

    def record_decision(self, freed_Nmm: float, available_Nmm: float, cost_Nmm: float) -> None:
        """The energies the release decision compared (:meth:`liverfx.fracture.CrackPath.decide`)."""
        self._set_last_trial(TrialRelease(freed_Nmm, available_Nmm, cost_Nmm))

    def _set_last_trial(self, trial: TrialRelease) -> None:
        self.last_trial, self._trial_is_new = trial, True

    # -- between steps -------------------------------------------------------------------------------------------
    def close_step(self, time_s: float) -> None:
        """After a step's crack loop: a trial made in it adds its release ratio to the trend."""
        self._freed_this_step = []
        if self._trial_is_new and self.last_trial.cost_Nmm > 0:
            self._ratio_history.append((time_s, self.last_trial.ratio))
            self._trial_is_new = False
            self._steps_since_trial = 0

    def interval_substeps(self, t_end_s: float, released_nodes: int) -> int:
        """How many substeps the interval to ``t_end_s`` needs so that the release ratio grows by at most
        ``ratio_step`` per substep: the first rupture, and so the peak force, is then located to about that
        fraction instead of to one output step."""
        if released_nodes > 0 or len(self._ratio_history) < 2:
            return 1
        (t0, r0), (t1, r1) = self._ratio_history[-2:]
        if not (r1 > r0 and t1 > t0):
            return 1
        step = self.settings.ratio_step
        predicted = self._predicted_ratio(t_end_s)
        if predicted < 1.0 - 2 * step:
            return 1
        return int(min(self.settings.max_ratio_substeps, max(1, math.ceil((predicted - r1) / step))))
