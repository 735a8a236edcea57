"""Prony series around a linear elastic base: Gokgol's ramp-and-hold against the closed-form convolution."""

import numpy as np
import pytest

from liverfx.boundary import constant
from liverfx.geometry import rectangle
from liverfx.materials.hyperelastic import LinearElastic, MooneyRivlin5
from liverfx.materials.prony import Prony
from liverfx.problem import SolidProblem
from liverfx.solve.stepper import Stepper

ALPHA, TAU_S = [0.278, 0.296], [1.162, 8.126]  # Gokgol Table 3, animal 1


def closed_form_stress_MPa(t_s, E_MPa, strain, ramp_s):
    """sigma(t) = int E_R(t - s) d eps/ds ds for eps rising linearly to ``strain`` over ``ramp_s``, then held."""
    alpha_inf = 1 - sum(ALPHA)

    def integral(tau):  # int_0^tau E_R / E0
        return alpha_inf * tau + sum(a * tj * (1 - np.exp(-tau / tj)) for a, tj in zip(ALPHA, TAU_S))

    rate = strain / ramp_s
    t = np.asarray(t_s, dtype=float)
    return E_MPa * rate * np.where(t <= ramp_s, integral(t), integral(t) - integral(t - ramp_s))


def test_prony_validates_its_parameters():
    base = LinearElastic(E_Pa=3000.0, poisson=0.45)
    with pytest.raises(ValueError, match="sum\\(alpha\\) = 1.1"):
        Prony(base, [0.5, 0.6], [1.0, 2.0])
    with pytest.raises(ValueError, match="same length"):
        Prony(base, [0.5], [1.0, 2.0])
    with pytest.raises(ValueError, match="tau_s = -1.0"):
        Prony(base, [0.5], [-1.0])
    law = Prony(base, ALPHA, TAU_S)
    assert law.relaxation_modulus_ratio(0.0) == pytest.approx(1.0)
    assert law.relaxation_modulus_ratio(1e6) == pytest.approx(1 - sum(ALPHA))


def ramp_and_hold(law, strain, mode="axisymmetric", hold_steps=125):
    height = 1.0
    problem = SolidProblem(rectangle(0.0, 0.0, 1.0, height, 0.5), mode, law, degree=1)
    top = constant(problem.mesh, 0.0)
    problem.fix("left", 0)
    problem.fix("bottom", 1)
    problem.fix("top", 1, top)
    stepper = Stepper(problem, update_loads=lambda t: setattr(top, "value", strain * height * min(t, 1.0)))
    times = np.concatenate([np.linspace(0.1, 1.0, 10), np.linspace(2.0, 126.0, hold_steps)])
    forces = []
    for t in times:
        stepper.step_to(t)
        forces.append(problem.reaction_force_N("top", 1))
    return times, np.array(forces)


def test_ramp_and_hold_matches_convolution_of_relaxation_modulus():
    E_Pa = 3000.0
    times, forces = ramp_and_hold(Prony(LinearElastic(E_Pa=E_Pa, poisson=0.45), ALPHA, TAU_S), strain=0.01)
    area = np.pi  # unit radius cylinder
    expected = closed_form_stress_MPa(times, E_Pa * 1e-6, 0.01, 1.0) * area
    assert np.max(np.abs(forces - expected) / np.abs(expected)) < 1e-4
    assert forces[-1] / forces[9] == pytest.approx(
        closed_form_stress_MPa(126.0, 1, 1, 1) / closed_form_stress_MPa(1.0, 1, 1, 1), rel=1e-6)


def test_finite_strain_prony_relaxes_to_the_long_term_fraction():
    # After a hold much longer than tau, the force is alpha_inf times the instantaneous-law force at the same
    # stretch: S relaxes to alpha_inf S0 in the finite-strain recursion too.
    base = MooneyRivlin5(C10_Pa=417.31, C01_Pa=417.09, C20_Pa=419.98, C11_Pa=418.68, C02_Pa=556.29,
                         bulk_modulus_Pa=80000.0)
    _, viscous = ramp_and_hold(Prony(base, ALPHA, TAU_S), strain=-0.2, hold_steps=400)
    _, elastic = ramp_and_hold(base, strain=-0.2, hold_steps=2)
    # The lateral stretch (and so the state) differs slightly between the relaxed and elastic solutions, so the
    # ratio is alpha_inf only to within the nonlinearity of the law at 20% compression.
    assert viscous[-1] / elastic[-1] == pytest.approx(1 - sum(ALPHA), rel=2e-2)
    assert abs(viscous[9]) > abs(viscous[-1])
