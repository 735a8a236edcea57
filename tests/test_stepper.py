"""The stepper: cut-back on divergence, a bounded number of retries, and an error naming the step."""

import numpy as np
import pytest
import ufl
from petsc4py import PETSc

from liverfx.geometry import rectangle
from liverfx.materials.hyperelastic import LinearElastic, NeoHookean
from liverfx.problem import SolidProblem
from liverfx.solve.snes import SolverDivergedError
from liverfx.solve.stepper import StepFailedError, Stepper


def punch(max_it, max_cutbacks, depth_mm=3.0):
    law = NeoHookean(shear_modulus_Pa=1000.0, bulk_modulus_Pa=50000.0)
    problem = SolidProblem(rectangle(0.0, 0.0, 10.0, 10.0, 2.0), "axisymmetric", law, degree=2)
    problem.fix("left", 0)
    problem.fix("bottom", 0)
    problem.fix("bottom", 1)
    profile = problem.prescribe("top", 1)
    stepper = Stepper(problem, max_cutbacks=max_cutbacks, solver_options={"snes_max_it": max_it},
                      update_loads=lambda t: profile.interpolate(
                          lambda x: -depth_mm * t * np.exp(-(x[0] / 3.0) ** 2)))
    return problem, stepper


def test_a_step_too_large_for_newton_is_cut_back_and_completed():
    reference_problem, reference = punch(max_it=25, max_cutbacks=6)
    for t in np.linspace(0.125, 1.0, 8):  # small steps: no cut-back needed
        assert reference.step_to(t).cutbacks == 0
    problem, stepper = punch(max_it=3, max_cutbacks=6)
    record = stepper.step_to(1.0)
    assert record.cutbacks >= 1 and record.substeps >= 2
    # the step's count holds every iteration, the 3 of each failed attempt too
    assert record.newton_iterations == stepper.solver.timings.newton_iterations
    assert problem.reaction_force_N("top", 1) == pytest.approx(reference_problem.reaction_force_N("top", 1),
                                                               rel=1e-8)


def test_bounded_cutbacks_then_a_clear_error():
    problem, stepper = punch(max_it=1, max_cutbacks=2)
    with pytest.raises(StepFailedError, match=r"step 1 from t = 0 s failed with dt = 0.25 s .*SNES did not "
                                              r"converge \(DIVERGED_MAX_IT"):
        stepper.step_to(1.0)
    assert np.allclose(problem.unknown.x.array, 0.0)  # the failed attempts left no trace
    assert stepper.time_s == 0.0


def test_no_substep_is_shorter_than_the_step_halved_max_cutbacks_times():
    """A remainder of the step is split no further than the shortest substep either (a fast fractional history is
    fitted down to it): failures at (0, 1), (0.5, 0.5) and (0.75, 0.25) leave a remainder of 0.25 that fails at the
    shortest size, and the step fails there instead of trying 0.125."""
    problem, stepper = punch(max_it=25, max_cutbacks=2)
    solve, tried = stepper.attempt, []
    refused = {(0.0, 1.0), (0.5, 0.5), (0.75, 0.25)}

    def attempt(t, dt):
        tried.append((t, dt))
        if (round(t, 12), round(dt, 12)) in refused:
            raise SolverDivergedError("refused", 0, 0, float("nan"))
        return solve(t, dt)

    stepper.attempt = attempt
    with pytest.raises(StepFailedError, match=r"from t = 0.75 s failed with dt = 0.25 s"):
        stepper.step_to(1.0)
    assert tried == [(0.0, 1.0), (0.0, 0.5), (0.5, 0.5), (0.5, 0.25), (0.75, 0.25)]
    assert stepper.time_s == 0.75  # the converged substeps stay committed
    refused.remove((0.75, 0.25))
    record = stepper.step_to(1.0)
    assert (record.substeps, record.cutbacks, tried[-1]) == (1, 0, (0.75, 0.25))


def test_a_converged_solve_that_fails_an_acceptance_check_is_cut_back_like_a_divergence():
    problem, stepper = punch(max_it=25, max_cutbacks=3)
    checked = []

    def not_beyond_a_quarter():  # refuses any state past a quarter of the load
        checked.append(stepper.time_s)
        return "past a quarter" if stepper.time_s > 0.25 + 1e-12 else None

    stepper.acceptance_checks.append(not_beyond_a_quarter)
    assert stepper.step_to(0.25).cutbacks == 0
    with pytest.raises(StepFailedError, match=r"past a quarter"):
        stepper.step_to(1.0)
    # every cut-back that converged was checked and refused; the committed state stayed at a quarter
    assert stepper.time_s == 0.25 and checked[0] == 0.25
    assert len(checked) >= 1 + 3 and all(t > 0.25 for t in checked[1:]), checked


def test_trial_solves_are_rejected_or_accepted_against_their_snapshot():
    problem, stepper = punch(max_it=25, max_cutbacks=6)
    stepper.step_to(0.5)
    committed = problem.unknown.x.array.copy()
    snapshot = stepper.snapshot()
    stepper.attempt(snapshot.time_s, 0.25)
    assert not np.allclose(problem.unknown.x.array, committed)
    stepper.reject(snapshot)
    assert np.array_equal(problem.unknown.x.array, committed) and stepper.time_s == 0.5
    stepper.attempt(snapshot.time_s, 0.25)
    record = stepper.accept(snapshot, newton_iterations=3)
    assert (record.step, record.time_s, record.newton_iterations) == (2, 0.75, 3)
    with pytest.raises(ValueError, match="snapshot was taken at step 1, but step 2 has been committed"):
        stepper.reject(snapshot)


def test_a_failed_attempt_leaves_the_unknown_as_it_was():
    problem, stepper = punch(max_it=1, max_cutbacks=0)
    before = problem.unknown.x.array.copy()
    with pytest.raises(SolverDivergedError):
        stepper.attempt(0.0, 1.0)
    assert np.array_equal(problem.unknown.x.array, before)


def test_plane_stress_linear_elastic_uniaxial():
    law = LinearElastic(E_Pa=2000.0, poisson=0.3)
    problem = SolidProblem(rectangle(0.0, 0.0, 1.0, 1.0, 0.5), "plane_stress", law, degree=1, thickness_mm=20.0)
    problem.fix("left", 0)
    problem.fix("bottom", 1)
    problem.fix("top", 1, 0.01)
    Stepper(problem).step_to(1.0)
    # uniaxial stress: force = E * strain * area (20 mm thick, 1 mm wide); lateral strain -nu * strain
    assert problem.reaction_force_N("top", 1) == pytest.approx(2000e-6 * 0.01 * 20.0, rel=1e-10)
    volume = problem.integrate(ufl.as_ufl(1.0))
    assert problem.integrate(problem.H[0, 0]) / volume == pytest.approx(-0.3 * 0.01, rel=1e-10)
    assert problem.integrate(problem.H[2, 2]) / volume == pytest.approx(-0.3 * 0.01, rel=1e-10)


def test_the_factorisation_follows_the_measured_symmetry_and_the_states_say():
    """A hyperelastic punch's tangent is symmetric (measured at build): it is factorised by Cholesky, to the
    same answer as LU; a state that declares its tangent unsymmetric (a contact) turns LU back on."""

    class Unsymmetric:
        tangent_is_symmetric = False

        def reset(self):
            pass

        def commit(self, t_s):
            pass

        def rollback(self):
            pass

    forces = {}
    for unsymmetric in (False, True):
        problem, stepper = punch(max_it=25, max_cutbacks=6)
        assert stepper.tangent_is_symmetric
        if unsymmetric:
            stepper.states.append(Unsymmetric())
        for t in (0.5, 1.0):
            stepper.step_to(t)
        pc = stepper.solver.snes.getKSP().getPC()
        assert pc.getType() == ("lu" if unsymmetric else "cholesky")
        forces[unsymmetric] = problem.reaction_force_N("top", 1)
    assert forces[False] == pytest.approx(forces[True], rel=1e-10)


@pytest.mark.parametrize("reason, fallback, expected", [
    (PETSc.SNES.ConvergedReason.DIVERGED_LINE_SEARCH, "cp", "fallback"),
    (PETSc.SNES.ConvergedReason.DIVERGED_LINE_SEARCH, None, "cut back"),
    (PETSc.SNES.ConvergedReason.DIVERGED_MAX_IT, "cp", "cut back"),
])
def test_a_failed_line_search_is_tried_again_with_the_fallback_before_a_cut_back(reason, fallback, expected):
    problem, stepper = punch(max_it=25, max_cutbacks=2, depth_mm=0.5)
    stepper.fallback_line_search = fallback
    solve, tried = stepper.attempt, []

    def attempt(t, dt, line_search=None):  # the solver's own line search fails the whole step
        tried.append((t, dt, line_search))
        if line_search is None and dt > 0.5:
            raise SolverDivergedError("refused", reason, 3, 1.0)
        return solve(t, dt, line_search=line_search)

    stepper.attempt = attempt
    record = stepper.step_to(1.0)
    if expected == "fallback":
        assert tried == [(0.0, 1.0, None), (0.0, 1.0, "cp")]
        assert (record.substeps, record.cutbacks, record.line_search_fallbacks) == (1, 0, 1)
    else:
        assert tried == [(0.0, 1.0, None), (0.0, 0.5, None), (0.5, 0.5, None)]
        assert (record.substeps, record.cutbacks, record.line_search_fallbacks) == (2, 1, 0)
    assert record.newton_iterations == stepper.solver.timings.newton_iterations + 3  # the refused solve's too
    assert stepper.time_s == 1.0


def test_a_fallback_that_fails_too_is_cut_back_and_its_iterations_counted():
    problem, stepper = punch(max_it=25, max_cutbacks=1, depth_mm=0.5)
    stepper.fallback_line_search = "l2"
    solve, tried = stepper.attempt, []

    def attempt(t, dt, line_search=None):
        tried.append((t, dt, line_search))
        if dt > 0.5:
            raise SolverDivergedError("refused", PETSc.SNES.ConvergedReason.DIVERGED_LINE_SEARCH, 2, 1.0)
        return solve(t, dt, line_search=line_search)

    stepper.attempt = attempt
    record = stepper.step_to(1.0)
    assert tried == [(0.0, 1.0, None), (0.0, 1.0, "l2"), (0.0, 0.5, None), (0.5, 0.5, None)]
    assert (record.cutbacks, record.line_search_fallbacks) == (1, 0)
    assert record.newton_iterations == stepper.solver.timings.newton_iterations + 4
    with pytest.raises(ValueError, match="fallback_line_search 'newton' is not one of basic, bt, l2, cp"):
        Stepper(problem, fallback_line_search="newton")
