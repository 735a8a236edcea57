"""Plane stress with finite-strain laws: H33 is an unknown DG field and P33 = 0 holds weakly.

Homogeneous states on a rectangle (exact in the FE space) against the 3-D closed form from W with the
out-of-plane stretch (and, in uniaxial stretch, the in-plane lateral one) traction-free; Prony around
Mooney-Rivlin against the small-strain convolution and the exact finite-strain limits of its recursion.
"""

import numpy as np
import pytest
import scipy.optimize
import ufl
from mpi4py import MPI

from liverfx.boundary import constant
from liverfx.geometry import rectangle
from liverfx.materials.hyperelastic import LinearElastic, MooneyRivlin5, NeoHookean
from liverfx.materials.presets import preset
from liverfx.problem import SolidProblem
from liverfx.solve.stepper import Stepper
from test_hyperelastic import GOKGOL_ANIMAL1_PA, d, energy_MPa

THICKNESS_MM, WIDTH_MM, HEIGHT_MM = 5.0, 1.0, 2.0
BULK_PA = 50 * 2 * (GOKGOL_ANIMAL1_PA["C10_Pa"] + GOKGOL_ANIMAL1_PA["C01_Pa"])


def traction_free_stretch(dW_dl):
    return scipy.optimize.brentq(dW_dl, 0.2, 3.0, xtol=1e-15)


def uniaxial_reference(stretch, c, bulk_Pa):
    """(lateral stretch, nominal stress MPa) of 3-D uniaxial stress along 1: l2 = l3 by isotropy."""
    lateral = traction_free_stretch(lambda l: d(lambda x: energy_MPa(stretch, x, l, c, bulk_Pa), l))
    return lateral, d(lambda x: energy_MPa(x, lateral, lateral, c, bulk_Pa), stretch)


def biaxial_reference(l1, l2, c, bulk_Pa):
    """(l3, P11, P22) with in-plane stretches l1, l2 prescribed and the thickness traction-free."""
    l3 = traction_free_stretch(lambda l: d(lambda x: energy_MPa(l1, l2, x, c, bulk_Pa), l))
    return (l3, d(lambda x: energy_MPa(x, l2, l3, c, bulk_Pa), l1),
            d(lambda x: energy_MPa(l1, x, l3, c, bulk_Pa), l2))


def h33_range(problem):
    values = problem.out_of_plane_gradient().x.array
    comm = problem.mesh.comm
    return (comm.allreduce(values.min() if values.size else np.inf, op=MPI.MIN),
            comm.allreduce(values.max() if values.size else -np.inf, op=MPI.MAX))


def stretched_rectangle(law, degree):
    """Rectangle fixed normally on left and bottom; returns the problem and the top displacement Constant."""
    problem = SolidProblem(rectangle(0.0, 0.0, WIDTH_MM, HEIGHT_MM, 0.5), "plane_stress", law, degree=degree,
                           thickness_mm=THICKNESS_MM)
    assert problem.out_of_plane_is_unknown
    problem.fix("left", 0)
    problem.fix("bottom", 1)
    top = constant(problem.mesh, 0.0)
    problem.fix("top", 1, top)
    return problem, top


@pytest.mark.parametrize("degree", [1, 2])
@pytest.mark.parametrize("stretch", [1.5, 0.7])
def test_mooney_rivlin_uniaxial_plane_stress(stretch, degree):
    law = MooneyRivlin5(bulk_modulus_Pa=BULK_PA, **GOKGOL_ANIMAL1_PA)
    problem, top = stretched_rectangle(law, degree)
    stepper = Stepper(problem, update_loads=lambda t: setattr(top, "value", (stretch - 1.0) * HEIGHT_MM * t))
    for t in np.linspace(0.1, 1.0, 10):
        stepper.step_to(t)
    lateral, nominal_MPa = uniaxial_reference(stretch, GOKGOL_ANIMAL1_PA, BULK_PA)
    assert abs(lateral - 1.0) > 0.1  # a real thickness change, not the plane-strain state
    force = problem.reaction_force_N("top", 1)
    assert force / (THICKNESS_MM * WIDTH_MM) == pytest.approx(nominal_MPa, rel=1e-8)
    low, high = h33_range(problem)
    assert low == pytest.approx(lateral - 1.0, abs=1e-9) and high == pytest.approx(lateral - 1.0, abs=1e-9)
    volume = problem.integrate(ufl.as_ufl(1.0))
    assert problem.integrate(problem.H[0, 0]) / volume == pytest.approx(lateral - 1.0, abs=1e-9)
    # det F with the solved F33: with F33 = 1 it would be stretch * lateral
    assert problem.minimum_jacobian() == pytest.approx(stretch * lateral ** 2, rel=1e-9)


def test_mooney_rivlin_equibiaxial_plane_stress():
    stretch = 1.2
    law = MooneyRivlin5(bulk_modulus_Pa=BULK_PA, **GOKGOL_ANIMAL1_PA)
    problem, top = stretched_rectangle(law, degree=2)
    right = problem.prescribe("right", 0)

    def loads(t):
        top.value = (stretch - 1.0) * HEIGHT_MM * t
        right.x.array[:] = (stretch - 1.0) * WIDTH_MM * t

    stepper = Stepper(problem, update_loads=loads)
    for t in np.linspace(0.2, 1.0, 5):
        stepper.step_to(t)
    l3, P11_MPa, P22_MPa = biaxial_reference(stretch, stretch, GOKGOL_ANIMAL1_PA, BULK_PA)
    assert problem.reaction_force_N("top", 1) / (THICKNESS_MM * WIDTH_MM) == pytest.approx(P22_MPa, rel=1e-8)
    assert problem.reaction_force_N("right", 0) / (THICKNESS_MM * HEIGHT_MM) == pytest.approx(P11_MPa, rel=1e-8)
    low, high = h33_range(problem)
    assert low == pytest.approx(l3 - 1.0, abs=1e-9) and high == pytest.approx(l3 - 1.0, abs=1e-9)
    assert problem.minimum_jacobian() == pytest.approx(stretch ** 2 * l3, rel=1e-9)


def test_neo_hookean_nearly_incompressible_thickness():
    mu_Pa, bulk_Pa = 1000.0, 1e4 * 1000.0
    l1, l2 = 1.4, 0.8
    law = NeoHookean(shear_modulus_Pa=mu_Pa, bulk_modulus_Pa=bulk_Pa)
    problem, top = stretched_rectangle(law, degree=2)
    right = problem.prescribe("right", 0)

    def loads(t):
        top.value = (l2 - 1.0) * HEIGHT_MM * t
        right.x.array[:] = (l1 - 1.0) * WIDTH_MM * t

    # K = 1e4 mu: a residual of rtol times the first one is a stress error of relative order 1e-6, so converge
    # further than the default to compare forces at 1e-8
    stepper = Stepper(problem, update_loads=loads, solver_options={"snes_rtol": 1e-14})
    for t in np.linspace(0.25, 1.0, 4):
        stepper.step_to(t)
    neo_hookean = dict(C10_Pa=0.5 * mu_Pa, C01_Pa=0.0, C20_Pa=0.0, C11_Pa=0.0, C02_Pa=0.0)
    l3, P11_MPa, P22_MPa = biaxial_reference(l1, l2, neo_hookean, bulk_Pa)
    low, high = h33_range(problem)
    assert low == pytest.approx(l3 - 1.0, abs=1e-9) and high == pytest.approx(l3 - 1.0, abs=1e-9)
    # J - 1 ~ mean stress / K ~ mu / K = 1e-4: the thickness follows incompressibility
    assert (1.0 + high) * l1 * l2 == pytest.approx(1.0, abs=3e-4)
    assert problem.reaction_force_N("top", 1) / (THICKNESS_MM * WIDTH_MM) == pytest.approx(P22_MPa, rel=1e-8)
    assert problem.reaction_force_N("right", 0) / (THICKNESS_MM * HEIGHT_MM) == pytest.approx(P11_MPa, rel=1e-8)


def prony_uniaxial(law, stretch, times, ramp_s):
    problem, top = stretched_rectangle(law, degree=1)
    stepper = Stepper(problem, update_loads=lambda t: setattr(
        top, "value", (stretch - 1.0) * HEIGHT_MM * min(t / ramp_s, 1.0)))
    forces, records = [], []
    for t in times:
        records.append(stepper.step_to(t))
        forces.append(problem.reaction_force_N("top", 1))
    return problem, np.array(forces), records


def test_prony_mooney_rivlin_small_strain_ramp_and_hold():
    law = preset("gokgol2012.animal1")  # Prony around MooneyRivlin5, bulk modulus 100 mu0
    mu, K = law.base.shear_modulus_MPa, law.base.bulk_modulus_MPa
    E_MPa, poisson = 9 * K * mu / (3 * K + mu), (3 * K - 2 * mu) / (2 * (3 * K + mu))
    strain, ramp_s = 1e-4, 1.0
    times = np.concatenate([np.linspace(0.1, 1.0, 10), [2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 126.0]])
    problem, forces, _ = prony_uniaxial(law, 1.0 + strain, times, ramp_s)

    def creep_integral(tau):  # int_0^tau g(s) ds
        return law.alpha_infinity * tau + sum(a * tj * (1 - np.exp(-tau / tj)) for a, tj in zip(law.alpha, law.tau_s))

    rate = strain / ramp_s
    expected = E_MPa * rate * np.where(times <= ramp_s, creep_integral(times),
                                       creep_integral(times) - creep_integral(times - ramp_s))
    stress = forces / (THICKNESS_MM * WIDTH_MM)
    assert np.max(np.abs(stress - expected) / expected) < 1e-3
    assert np.all(np.diff(forces[9:]) < 0)  # relaxes throughout the hold
    assert forces[-1] / forces[9] < 0.5
    # the relaxation is uniform, so the thickness strain stays -nu strain
    low, high = h33_range(problem)
    assert low == pytest.approx(-poisson * strain, rel=1e-3) and high == pytest.approx(-poisson * strain, rel=1e-3)


def test_prony_mooney_rivlin_finite_strain_limits():
    # One step to the stretch: h_j = alpha_j g_j S0 with g_j = (1 - exp(-dt/tau_j)) tau_j / dt, so S = c S0 and
    # the state is the elastic one with forces times c. After a long hold S -> alpha_inf S0 at the elastic state.
    law = preset("gokgol2012.animal1")
    stretch, dt = 1.2, 0.5
    times = [dt, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 400.0]
    problem, forces, records = prony_uniaxial(law, stretch, times, ramp_s=dt)
    assert records[0].cutbacks == 0 and records[0].substeps == 1  # the closed form assumes one step
    coefficients = {k: v for k, v in law.base.values.items() if k != "bulk_modulus_Pa"}
    lateral, nominal_MPa = uniaxial_reference(stretch, coefficients, law.base.bulk_modulus_Pa)
    c = law.alpha_infinity + sum(a * (1 - np.exp(-dt / tau)) * tau / dt for a, tau in zip(law.alpha, law.tau_s))
    stress = forces / (THICKNESS_MM * WIDTH_MM)
    assert stress[0] == pytest.approx(c * nominal_MPa, rel=1e-8)
    assert stress[-1] == pytest.approx(law.alpha_infinity * nominal_MPa, rel=1e-8)
    low, high = h33_range(problem)
    assert low == pytest.approx(lateral - 1.0, abs=1e-9) and high == pytest.approx(lateral - 1.0, abs=1e-9)


def test_plane_stress_rejects_the_mixed_formulation():
    law = MooneyRivlin5(bulk_modulus_Pa=BULK_PA, **GOKGOL_ANIMAL1_PA)
    tagged = rectangle(0.0, 0.0, 1.0, 1.0, 0.5)
    with pytest.raises(ValueError, match=r"plane_stress with formulation 'mixed' \(u-p\) is not supported, nor "
                                         r"needed: .*thickness change F33 takes up the incompressibility"):
        SolidProblem(tagged, "plane_stress", law, formulation="mixed")


def test_small_strain_law_keeps_the_condensed_out_of_plane_strain():
    problem = SolidProblem(rectangle(0.0, 0.0, 1.0, 1.0, 0.5), "plane_stress",
                           LinearElastic(E_Pa=2000.0, poisson=0.3), degree=1)
    assert not problem.out_of_plane_is_unknown and problem.space is problem.displacement_space
    with pytest.raises(ValueError, match="out_of_plane_gradient: H33 is an unknown only"):
        problem.out_of_plane_gradient()
