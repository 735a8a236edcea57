"""Time stepping: one SNES solve per step, cut-back on failure, internal variables committed after success.

A step from t to t + dt sets the problem's ``time`` and ``dt`` Constants, calls ``update_loads(t + dt)`` (which
sets the caller's load and displacement Constants) and the law's ``prepare``, and solves. A step fails when SNES
diverges or, in finite strain, when an element inverts (det F <= 0 at a quadrature point: an energy written in C
cannot see the inversion, so Newton may "converge" to a meaningless state). A failed step restores the unknown,
halves dt and tries again, down to the step halved ``max_cutbacks`` times; after a success dt grows back
(doubling) toward the requested step. A solve whose line search failed is first tried again over the same dt
with ``fallback_line_search``, when one is given. Only converged states are committed to the law's history.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from petsc4py import PETSc

from liverfx.solve.snes import LINE_SEARCH_TYPES, SNESSolver, SolverDivergedError


#: The random displacements at which the tangent's symmetry is measured: this fraction of the mesh's extent
#: (strains of 1e-3 on cells 1 % of the extent, 0.1 on cells 1e-4 of it: away from the reference state, where
#: a law's nonlinearity shows, and far from inverting a cell).
SYMMETRY_PROBE_SCALE = 1e-5

#: Between two updates of a fixed point (every constraint ``accepts_inexact_solves``: a cohesive law's damage) a
#: solve stops at this fraction of the step's first residual: the next update moves the solution by more than
#: the rest of the iterations would. The attempt ends with a solve to the step's own accuracy and checks the
#: constraints again there. On the main demo, with plain damage updates, this kept the peak and the final force to
#: 1e-4 of their values and saved 29 % of the Newton iterations (1784 -> 1274); stopping at 1e-4 of the first
#: residual instead moved them by 0.2-0.4 %.
INEXACT_UPDATE_RTOL = 1e-6


def _extent_mm(mesh) -> float:
    """The diagonal of the mesh's bounding box (collective)."""
    from mpi4py import MPI

    points = mesh.geometry.x
    local_low = points.min(axis=0) if len(points) else np.full(points.shape[1], np.inf)
    local_high = points.max(axis=0) if len(points) else np.full(points.shape[1], -np.inf)
    low, high = np.empty_like(local_low), np.empty_like(local_high)
    mesh.comm.Allreduce(local_low, low, op=MPI.MIN)
    mesh.comm.Allreduce(local_high, high, op=MPI.MAX)
    return float(np.linalg.norm(high - low))


class StepFailedError(RuntimeError):
    """A step could not be completed even after the allowed cut-backs."""

    def __init__(self, step: int, time_s: float, dt_s: float, cause: str):
        self.step, self.time_s, self.dt_s, self.cause = step, time_s, dt_s, cause
        super().__init__(f"step {step} from t = {time_s:.6g} s failed with dt = {dt_s:.3g} s after the allowed "
                         f"cut-backs: {cause}")


@dataclass(frozen=True, eq=False)
class StepperSnapshot:
    """The committed state a trial solve starts from (see :meth:`Stepper.snapshot`)."""

    time_s: float
    unknown: np.ndarray
    step_count: int


@dataclass
class StepRecord:
    step: int
    time_s: float
    #: every Newton iteration the step took, those of the solves that failed before a cut-back included (a
    #: record of :meth:`Stepper.accept`: what the caller counted)
    newton_iterations: int
    substeps: int
    cutbacks: int
    wall_time_s: float
    #: substeps solved by the fallback line search after the options' line search had failed them
    line_search_fallbacks: int = 0


class Stepper:
    def __init__(self, problem, *, update_loads: Callable[[float], None] | None = None,
                 solver_options: dict | None = None, max_cutbacks: int = 6, check_inversion: bool | None = None,
                 prefix: str | None = None, on_commit: list[Callable[[float], None]] | None = None,
                 states: list | None = None, augmented: list | None = None, max_augmentations: int = 0,
                 fallback_line_search: str | None = None, update_observers: list | None = None):
        self.problem = problem
        self.update_loads = update_loads or (lambda t_s: None)
        #: Called with the time after each converged (sub)step, after the law's own commit: contact slip
        #: references and energy bookkeeping advance here, so cut-back substeps are accounted for too.
        self.on_commit = list(on_commit or [])
        #: Further internal-variable holders (contact slip references) with prepare(t) / commit(t) / rollback(),
        #: treated exactly like the law's state.
        self.states = ([problem.state] if problem.state is not None else []) + list(states or [])
        self.solver = SNESSolver(problem.residual(), problem.unknown, problem.bcs,
                                 quadrature_degree=problem.quadrature_degree, options=solver_options, prefix=prefix)
        #: the Jacobian's symmetry, measured once at a state of small random displacements: with the states' say
        #: (a contact with friction is not symmetric) it picks the factorisation before each solve
        self.tangent_is_symmetric = self.solver.jacobian_is_symmetric(SYMMETRY_PROBE_SCALE * _extent_mm(problem.mesh))
        self.max_cutbacks = int(max_cutbacks)
        #: the line search (liverfx.solve.snes.LINE_SEARCH_TYPES) a substep whose solve failed in its line search
        #: is tried again with, over the same dt, before it is cut back; None: cut back at once
        self.fallback_line_search = fallback_line_search
        if fallback_line_search is not None and fallback_line_search not in LINE_SEARCH_TYPES:
            raise ValueError(f"stepper: fallback_line_search {fallback_line_search!r} is not one of "
                             f"{', '.join(LINE_SEARCH_TYPES)}")
        finite = getattr(problem.law, "finite_strain", True)
        self.check_inversion = finite if check_inversion is None else check_inversion
        #: Checks of a converged solve, each returning None or what is wrong with it: a solve that fails one is
        #: treated as one that did not converge (cut back, then raised), as an inverted element is.
        self.acceptance_checks: list[Callable[[], str | None]] = []
        #: Constraints enforced by updates between Newton solves (augmented Lagrangian contact, a cohesive law's
        #: damage): each
        #: has augmentation_needed() -> None or what is violated, augment(), multiplier_values() and
        #: restore_multiplier(values). A solve is repeated after an update up to ``max_augmentations`` times; a
        #: constraint still violated then fails the solve, which is cut back like one that did not converge.
        self.augmented = list(augmented or [])
        #: Told of each update between the solves of one attempt: before_update() after a converged solve and
        #: before the update, after_update() after it, updates_abandoned() when the attempt fails. The energy
        #: ledger integrates the work along the solves (a cohesive crack's run at fixed tool position).
        self.update_observers = list(update_observers or [])
        self.max_augmentations = int(max_augmentations)
        if self.max_augmentations < 0:
            raise ValueError(f"stepper: max_augmentations must be >= 0, got {max_augmentations}")
        if self.augmented and self.max_augmentations == 0:
            raise ValueError("stepper: augmented constraints need max_augmentations >= 1")
        self.step_count = 0
        self.records: list[StepRecord] = []
        #: multiplier updates solved so far (each one more Newton solve)
        self.augmentations_done = 0

    def reset(self) -> None:
        """Time 0, no steps taken, every internal-variable holder at its start; the caller zeroes the unknown
        and the quadrature store (:meth:`liverfx.model.Model.reset`)."""
        self.problem.time.value = 0.0
        self.problem.dt.value = 1.0
        self.step_count = 0
        self.records = []
        self.augmentations_done = 0
        for state in self.states:
            state.reset()

    @property
    def time_s(self) -> float:
        return float(self.problem.time.value)

    def attempt(self, t_start: float, dt: float, line_search: str | None = None) -> int:
        """One solve from the last committed state at ``t_start`` over ``dt``, nothing committed, with the
        solver's line search or ``line_search``. On failure (also an inverted element) the unknown is as it was
        before the call and SolverDivergedError is raised."""
        problem = self.problem
        saved = problem.unknown.x.array.copy()
        problem.dt.value = dt
        problem.time.value = t_start + dt
        self.update_loads(t_start + dt)
        for state in self.states:
            if hasattr(state, "prepare"):
                state.prepare(t_start + dt)
        self.solver.factorise_symmetric(self.tangent_is_symmetric and all(
            getattr(state, "tangent_is_symmetric", True) for state in self.states))
        label = f"step {self.step_count + 1} (t = {t_start:.6g} -> {t_start + dt:.6g} s)"
        multipliers = [constraint.multiplier_values() for constraint in self.augmented]
        iterations = 0
        exhausted = None
        try:
            iterations = self._solve_and_check(label, line_search=line_search)
            # the accuracy the step's first solve was asked for, as an absolute residual: the solves after an
            # update start next to it and are held to the same, not to rtol times their own start
            rtol = self.solver.snes.getTolerances()[0]
            step_accuracy = rtol * self.solver.initial_residual_norm
            # a fixed point's solves between its updates stop earlier (INEXACT_UPDATE_RTOL), the last one does not
            update_accuracy = max(step_accuracy, INEXACT_UPDATE_RTOL * self.solver.initial_residual_norm) \
                if self._inexact_solves_allowed() else step_accuracy
            violated = self._violated_constraints()
            exact = True
            update = 0
            while violated or not exact:
                if not violated:  # the last update's solve was an inexact iterate: solve it exactly, check again
                    iterations += self._solve_and_check(f"{label}, after the updates", step_accuracy, line_search)
                    exact = True
                    violated = self._violated_constraints()
                    continue
                if update == self.max_augmentations:
                    break
                update += 1
                for observer in self.update_observers:
                    observer.before_update()
                solved, converged = self._update_and_solve(f"{label}, augmentation {update}", update_accuracy,
                                                           line_search)
                exact = converged and update_accuracy == step_accuracy
                iterations += solved
                self.augmentations_done += 1
                violated = self._violated_constraints()
            if violated:
                exhausted = SolverDivergedError(f"{label}: {violated[0]} after {self.max_augmentations} "
                                                "augmentations", 0, iterations, float("nan"))
                raise exhausted
        except SolverDivergedError as failure:
            if failure is not exhausted:
                failure.iterations += iterations  # the solves of this attempt before the one that failed
            problem.unknown.x.array[:] = saved
            for constraint, values in zip(self.augmented, multipliers):
                constraint.restore_multiplier(values)
            for observer in self.update_observers:
                observer.updates_abandoned()
            raise
        return iterations

    def _inexact_solves_allowed(self) -> bool:
        return bool(self.augmented) and all(getattr(c, "accepts_inexact_solves", False) for c in self.augmented)

    def _update_and_solve(self, label: str, accuracy: float, line_search: str | None) -> tuple[int, bool]:
        """Update every constraint and solve again to the absolute residual ``accuracy``: (Newton iterations,
        whether the solve converged).

        When every constraint takes inexact solves between its updates (``accepts_inexact_solves``, a cohesive
        law's damage: a fixed point), a solve that ends at snes_max_it is kept as the next iterate, and the
        attempt ends with an exact solve once no update is needed (the 4 mm needle's first run on the 0.25 mm path
        stalled in one solve at 2.4e-4 N, however short its update). A constraint whose update can be taken in
        smaller parts (``shorten_update()`` True) is, when the solve fails otherwise: the state and every
        multiplier go back to before the update, which is taken again shorter."""
        inexact_allowed = self._inexact_solves_allowed()
        start = self.problem.unknown.x.array.copy()
        values = [constraint.multiplier_values() for constraint in self.augmented]
        iterations = 0
        while True:
            for constraint in self.augmented:
                constraint.augment()
            for observer in self.update_observers:
                observer.after_update()
            try:
                iterations += self._solve_and_check(label, accuracy, line_search)
            except SolverDivergedError as failure:
                if inexact_allowed and failure.reason == PETSc.SNES.ConvergedReason.DIVERGED_MAX_IT:
                    self.solver.take_last_iterate()
                    return iterations + failure.iterations, False
                shortened = [c.shorten_update() for c in self.augmented if hasattr(c, "shorten_update")]
                if not any(shortened):
                    failure.iterations += iterations
                    raise
                iterations += failure.iterations
                self.problem.unknown.x.array[:] = start
                for constraint, value in zip(self.augmented, values):
                    constraint.restore_multiplier(value)
                continue
            for constraint in self.augmented:
                if hasattr(constraint, "update_converged"):
                    constraint.update_converged()
            return iterations, True

    def _violated_constraints(self) -> list[str]:
        return [found for found in (c.augmentation_needed() for c in self.augmented) if found]

    def _solve_and_check(self, label: str, absolute_tolerance: float | None = None,
                         line_search: str | None = None) -> int:
        iterations = self.solver.solve(label=label, absolute_tolerance=absolute_tolerance, line_search=line_search)
        if self.check_inversion:
            jacobian = self.problem.minimum_jacobian()
            if not jacobian > 0.0:
                raise SolverDivergedError(f"{label}: inverted element, min det F = {jacobian:.3e}", 0,
                                          iterations, float("nan"))
        for check in self.acceptance_checks:
            problem_found = check()
            if problem_found:
                raise SolverDivergedError(f"{label}: {problem_found}", 0, iterations, float("nan"))
        return iterations

    def _commit(self, t_s: float) -> None:
        for state in self.states:
            state.commit(t_s)
        for hook in self.on_commit:
            hook(t_s)

    # -- trial solves (crack release): solve, then accept or roll back -------------------------------------
    def snapshot(self) -> StepperSnapshot:
        """The committed state that the trial solves which follow start from: :meth:`accept` or :meth:`reject`
        take it."""
        return StepperSnapshot(self.time_s, self.problem.unknown.x.array.copy(), self.step_count)

    def accept(self, snapshot: StepperSnapshot, *, newton_iterations: int = 0,
               wall_time_s: float = 0.0) -> StepRecord:
        """Commit the trial solves since ``snapshot`` as a step of their own."""
        self._check_current(snapshot)
        t = self.time_s
        self._commit(t)
        self.step_count += 1
        record = StepRecord(self.step_count, t, newton_iterations, 1, 0, wall_time_s)
        self.records.append(record)
        return record

    def reject(self, snapshot: StepperSnapshot) -> None:
        """Undo the trial solves since ``snapshot``: the unknown, the time, and the law's view of its committed
        state."""
        self._check_current(snapshot)
        self.problem.unknown.x.array[:] = snapshot.unknown
        self.problem.time.value = snapshot.time_s
        self._rollback()
        self.update_loads(snapshot.time_s)

    def _check_current(self, snapshot: StepperSnapshot) -> None:
        if snapshot.step_count != self.step_count:
            raise ValueError(f"stepper: the snapshot was taken at step {snapshot.step_count}, but step "
                             f"{self.step_count} has been committed since")

    def _rollback(self) -> None:
        for state in self.states:
            if hasattr(state, "rollback"):
                state.rollback()

    def _undo_attempt(self, t_start: float) -> None:
        """After a failed :meth:`attempt` from ``t_start`` (which restored the unknown): the time and the
        internal-variable holders back at the committed state."""
        self.problem.time.value = t_start
        self._rollback()

    def attempt_or_fall_back(self, t_start: float, dt: float) -> tuple[int, bool]:
        """:meth:`attempt`, and once more with the fallback line search if its line search failed: the Newton
        iterations, and whether the fallback solved it. A failure raised counts the iterations of both."""
        try:
            return self.attempt(t_start, dt), False
        except SolverDivergedError as failure:
            if (self.fallback_line_search is None
                    or failure.reason != PETSc.SNES.ConvergedReason.DIVERGED_LINE_SEARCH):
                raise
            spent = failure.iterations
        self._undo_attempt(t_start)
        try:
            return spent + self.attempt(t_start, dt, line_search=self.fallback_line_search), True
        except SolverDivergedError as failure:
            failure.iterations += spent
            raise

    def step_to(self, t_end_s: float) -> StepRecord:
        """Advance from the current time to ``t_end_s``, cutting back as needed.

        Substeps are whole multiples of the shortest one, the step halved ``max_cutbacks`` times, so that no
        substep is ever shorter (a law fitted to a range of steps, such as the fast fractional history, relies
        on it): a remainder of the step is never split below it either, and a failure at that size fails the
        step."""
        start_wall = _time.perf_counter()
        t_start = self.time_s
        if not t_end_s > t_start:
            raise ValueError(f"step_to: t_end_s = {t_end_s} must be after the current time {t_start}")
        units = 2 ** self.max_cutbacks
        unit_s = (t_end_s - t_start) / units
        done = 0
        size = units
        iterations = substeps = cutbacks = fallbacks = 0
        while done < units:
            size = min(size, units - done)
            t = t_start + done * unit_s
            dt = t_end_s - t if done + size == units else size * unit_s
            try:
                spent, fell_back = self.attempt_or_fall_back(t, dt)
                iterations += spent
                fallbacks += fell_back
            except SolverDivergedError as failure:
                iterations += failure.iterations
                self._undo_attempt(t)
                cutbacks += 1
                if size == 1:
                    raise StepFailedError(self.step_count + 1, t, dt, str(failure)) from failure
                size //= 2
                continue
            done += size
            self._commit(t + dt)
            substeps += 1
            size = min(2 * size, units)
        self.problem.time.value = t_end_s
        self.step_count += 1
        record = StepRecord(self.step_count, t_end_s, iterations, substeps, cutbacks,
                            _time.perf_counter() - start_wall, fallbacks)
        self.records.append(record)
        return record
