"""Kobayashi's fractional law on a homogeneous plane-stress block: creep against eq. (2), both solution paths.

The block (unit square, 20 mm thick like Kobayashi's slab) has rollers on its left and bottom sides and a uniform
traction on its top side, so its state is uniaxial stress and the FE solution is the scalar law's solution.
"""

import math

import numpy as np
import pytest
import scipy.optimize
import ufl

from liverfx.boundary import constant
from liverfx.geometry import rectangle
from liverfx.materials.fractional import KobayashiFractional, virtual_load
from liverfx.materials.fractional_history import FullHistory
from liverfx.problem import SolidProblem
from liverfx.solve.stepper import Stepper

K = 0.1
TABLE_1A = dict(E0_Pa=1200.0, eps0=0.1, a_eps=21000.0, k=K, poisson=0.45)


def creep(law_kwargs, stress_history_Pa, times_s, path, history="full", max_time_s=31.0):
    """Axial strain eps_yy(t) of the block under the traction sigma(t) (Pa) at the given times."""
    law = KobayashiFractional(history=history, history_max_time_s=max_time_s, history_min_step_s=0.01,
                              **law_kwargs)
    tagged = rectangle(0.0, 0.0, 1.0, 1.0, 1.0)
    traction = constant(tagged.mesh, 0.0)
    problem = SolidProblem(tagged, "plane_stress", law if path == "general" else law.elastic_law(),
                           thickness_mm=20.0, degree=1)
    problem.fix("left", 0)
    problem.fix("bottom", 1)
    problem.add_traction("top", ufl.as_vector([0.0, traction]))
    grid = np.concatenate([[0.0], times_s])
    sigma = np.array([stress_history_Pa(t) for t in grid])

    def loads(t_s):
        value = np.interp(t_s, grid, sigma) if path == "general" else virtual_load(grid, sigma, K, t_s)
        traction.value = value * 1e-6

    stepper = Stepper(problem, update_loads=loads)
    volume = problem.integrate(ufl.as_ufl(1.0))
    strains = []
    for t in times_s:
        stepper.step_to(t)
        strains.append(problem.integrate(problem.H[1, 1]) / volume)
    return np.array(strains)


def relative_errors(strains, times, exact, at=(1.0, 10.0, 30.0)):
    return [abs(strains[np.argmin(abs(times - t))] / exact(t) - 1.0) for t in at]


@pytest.mark.parametrize("path,history", [("general", "full"), ("general", "fast"), ("virtual_force", "full")])
def test_linear_creep_follows_power_law(path, history):
    tau_c = 10.0  # Pa: strain about 0.01, below eps0
    exact = lambda t: tau_c * t ** K / (TABLE_1A["E0_Pa"] * math.gamma(1 + K))  # noqa: E731
    errors = {}
    for dt in (0.1, 0.05):
        times = np.round(np.arange(dt, 30.0 + dt / 2, dt), 10)
        strains = creep(TABLE_1A, lambda t: tau_c, times, path, history)
        errors[dt] = relative_errors(strains, times, exact)
    assert max(errors[0.1]) < 0.01
    if path == "virtual_force":
        # D^-k of a piecewise-linear load is exact: nothing left to converge.
        assert max(errors[0.05]) < 1e-9
    else:
        orders = [math.log(a / b, 2) for a, b in zip(errors[0.1], errors[0.05])]
        assert min(orders) > 0.9, f"observed orders {orders}"


@pytest.mark.parametrize("path", ["general", "virtual_force"])
def test_linear_ramp_creep(path):
    rate = 2.0  # Pa/s
    exact = lambda t: rate * t ** (1 + K) / (TABLE_1A["E0_Pa"] * math.gamma(2 + K))  # noqa: E731
    times = np.round(np.arange(0.1, 30.05, 0.1), 10)
    law = dict(TABLE_1A, eps0=10.0)  # keep the whole ramp in the linear regime
    strains = creep(law, lambda t: rate * t, times, path)
    assert max(relative_errors(strains, times, exact)) < 0.01


def test_nonlinear_creep_matches_scalar_solution_general_path():
    sigma_Pa, nu = 150.0, TABLE_1A["poisson"]
    law = KobayashiFractional(**TABLE_1A)
    times = np.round(np.arange(0.1, 10.05, 0.1), 10)
    strains = creep(TABLE_1A, lambda t: sigma_Pa, times, "general")
    # Scalar: E(eps_r(eps)) * L1[eps]_n = sigma with eps_r = 2/3 (1 + nu) eps in uniaxial stress.
    history = FullHistory(K, 1)
    reference, previous = [], 0.0
    for t in times:
        c, m = history.coefficients(t)
        c, m = float(c), float(np.asarray(m).ravel()[0])
        residual = lambda e: law.scalar_modulus_Pa(2 / 3 * (1 + nu) * e) * (c * (e - previous) + m) - sigma_Pa  # noqa
        previous = scipy.optimize.brentq(residual, previous - 1.0, previous + 1.0, xtol=1e-15)
        history.commit(t, np.array([previous]))
        reference.append(previous)
    reference = np.array(reference)
    assert reference.max() > TABLE_1A["eps0"] / (2 / 3 * (1 + nu))  # the test really is past eps0
    assert np.max(np.abs(strains / reference - 1)) < 1e-6


def test_nonlinear_creep_matches_scalar_solution_virtual_force_path():
    sigma_Pa, nu = 150.0, TABLE_1A["poisson"]
    law = KobayashiFractional(**TABLE_1A)
    times = np.round(np.arange(0.5, 10.05, 0.5), 10)
    strains = creep(TABLE_1A, lambda t: sigma_Pa, times, "virtual_force")
    # Scalar: E(eps_r(eps)) eps = D^-k sigma = sigma t^k / Gamma(1 + k).
    reference = [scipy.optimize.brentq(
        lambda e: law.scalar_modulus_Pa(2 / 3 * (1 + nu) * e) * e - sigma_Pa * t ** K / math.gamma(1 + K),
        0.0, 2.0, xtol=1e-15) for t in times]
    assert np.max(reference) > TABLE_1A["eps0"]
    assert np.max(np.abs(strains / np.array(reference) - 1)) < 1e-6


def test_fast_history_matches_full_history_over_1000_steps():
    times = np.round(np.arange(0.03, 30.0 + 0.015, 0.03), 10)
    assert len(times) >= 1000
    load = lambda t: 60.0 + 50.0 * math.sin(0.4 * t)  # noqa: E731  (crosses eps0: nonlinear regime too)
    full = creep(TABLE_1A, load, times, "general", history="full")
    fast = creep(TABLE_1A, load, times, "general", history="fast")
    assert np.max(np.abs(fast - full) / np.max(np.abs(full))) < 1e-4
