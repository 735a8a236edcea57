"""Mooney-Rivlin and neo-Hookean laws: homogeneous uniaxial states against the closed form from W."""

import numpy as np
import pytest
import scipy.optimize
import ufl

from liverfx.geometry import rectangle
from liverfx.materials.hyperelastic import MooneyRivlin5, NeoHookean
from liverfx.problem import SolidProblem
from liverfx.solve.stepper import Stepper
from liverfx.boundary import constant

GOKGOL_ANIMAL1_PA = dict(C10_Pa=417.31, C01_Pa=417.09, C20_Pa=419.98, C11_Pa=418.68, C02_Pa=556.29)


def energy_MPa(l1, l2, l3, c, bulk_Pa):
    """W of MooneyRivlin5 (log-barrier volumetric) from principal stretches, numpy, complex-safe."""
    J = l1 * l2 * l3
    I1 = l1 ** 2 + l2 ** 2 + l3 ** 2
    I2 = (l1 * l2) ** 2 + (l2 * l3) ** 2 + (l3 * l1) ** 2
    a, b = J ** (-2 / 3) * I1 - 3, J ** (-4 / 3) * I2 - 3
    iso = c["C10_Pa"] * a + c["C01_Pa"] * b + c["C20_Pa"] * a * a + c["C11_Pa"] * a * b + c["C02_Pa"] * b * b
    return 1e-6 * (iso + 0.25 * bulk_Pa * (J * J - 1 - 2 * np.log(J)))


def d(f, x, h=1e-30):
    """Complex-step derivative: exact to round-off, so the analytic reference is good to 1e-14."""
    return np.imag(f(x + 1j * h)) / h


def analytic_nominal_stress_MPa(stretch, mode, c, bulk_Pa):
    if mode == "plane_strain":  # lambda_z = 1; traction-free lateral: dW/dl_lateral = 0
        lateral = scipy.optimize.brentq(lambda l: d(lambda x: energy_MPa(x, stretch, 1.0, c, bulk_Pa), l),
                                        0.3, 3.0, xtol=1e-15)
        return d(lambda x: energy_MPa(lateral, x, 1.0, c, bulk_Pa), stretch)
    # axisymmetric: lambda_r = lambda_theta
    lateral = scipy.optimize.brentq(lambda l: d(lambda x: energy_MPa(x, stretch, x, c, bulk_Pa), l),
                                    0.3, 3.0, xtol=1e-15)
    return d(lambda x: energy_MPa(lateral, x, lateral, c, bulk_Pa), stretch)


@pytest.mark.parametrize("mode", ["plane_strain", "axisymmetric"])
@pytest.mark.parametrize("stretch", [1.5, 0.7])
def test_mooney_rivlin_uniaxial_matches_closed_form(mode, stretch):
    bulk_Pa = 50 * 2 * (GOKGOL_ANIMAL1_PA["C10_Pa"] + GOKGOL_ANIMAL1_PA["C01_Pa"])
    law = MooneyRivlin5(bulk_modulus_Pa=bulk_Pa, **GOKGOL_ANIMAL1_PA)
    height = 2.0
    tagged = rectangle(0.0, 0.0, 1.0, height, 0.5)
    problem = SolidProblem(tagged, mode, law, degree=1)
    top = constant(problem.mesh, 0.0)
    problem.fix("left", 0)        # symmetry plane (the axis in axisymmetry)
    problem.fix("bottom", 1)
    problem.fix("top", 1, top)
    stepper = Stepper(problem, update_loads=lambda t: setattr(top, "value", (stretch - 1.0) * height * t))
    for t in np.linspace(0.1, 1.0, 10):
        stepper.step_to(t)
    area = problem.integrate(ufl.as_ufl(1.0)) / height  # reference area (mm^2) of the top face
    force = problem.reaction_force_N("top", 1)
    expected = analytic_nominal_stress_MPa(stretch, mode, GOKGOL_ANIMAL1_PA, bulk_Pa)
    assert force / area == pytest.approx(expected, rel=1e-8)
    assert problem.minimum_jacobian() > 0


def test_neo_hookean_small_strain_limit():
    # At 0.1% stretch the neo-Hookean law must give E = 9 K mu / (3 K + mu) in uniaxial stress (axisymmetric).
    mu_Pa, bulk_Pa = 1000.0, 20000.0
    law = NeoHookean(shear_modulus_Pa=mu_Pa, bulk_modulus_Pa=bulk_Pa)
    tagged = rectangle(0.0, 0.0, 1.0, 1.0, 0.5)
    problem = SolidProblem(tagged, "axisymmetric", law, degree=1)
    problem.fix("left", 0)
    problem.fix("bottom", 1)
    problem.fix("top", 1, 1e-3)
    Stepper(problem).step_to(1.0)
    area = np.pi * 1.0 ** 2
    E_MPa = 9 * bulk_Pa * mu_Pa / (3 * bulk_Pa + mu_Pa) * 1e-6
    assert problem.reaction_force_N("top", 1) / area == pytest.approx(E_MPa * 1e-3, rel=2e-3)


@pytest.mark.parametrize("law", [
    MooneyRivlin5(C10_Pa=400.0, C01_Pa=150.0, C20_Pa=80.0, C11_Pa=-30.0, C02_Pa=20.0, bulk_modulus_Pa=1e5),
    MooneyRivlin5(C10_Pa=400.0, C01_Pa=150.0, C20_Pa=80.0, C11_Pa=-30.0, C02_Pa=20.0, bulk_modulus_Pa=1e5,
                  volumetric="quadratic"),
    NeoHookean(shear_modulus_Pa=1000.0, bulk_modulus_Pa=5e4)], ids=["mr5", "mr5-quadratic", "neo"])
def test_the_second_piola_kirchhoff_stress_is_the_inverse_of_F_times_the_first(law):
    """S = 2 dW/dC (what the Prony series wraps, for its cheaper Jacobian) equals F^-1 dW/dH at a general
    deformation: stretched, sheared, with a hoop stretch and a volume change."""
    import dolfinx.fem
    from mpi4py import MPI

    from liverfx.forms import compile_form

    mesh = rectangle(0.0, 0.0, 1.0, 1.0, 1.0).mesh
    H = ufl.as_matrix([[0.3, -0.2, 0.0], [0.15, -0.25, 0.0], [0.0, 0.0, 0.1]])
    S, P = law.second_piola_kirchhoff(H), law.stress(H)
    reference = ufl.inv(ufl.Identity(3) + H) * P
    dx = ufl.dx(domain=mesh)

    def mean(expression):  # over the unit square: the constant value, with one form compiled per call
        return mesh.comm.allreduce(dolfinx.fem.assemble_scalar(compile_form(expression * dx, quadrature_degree=0)),
                                   op=MPI.SUM)

    difference = mean(ufl.inner(S - reference, S - reference)) ** 0.5
    size = mean(ufl.inner(reference, reference)) ** 0.5
    assert size > 1e-4  # a real stress, not two zeros
    assert difference <= 1e-12 * size
