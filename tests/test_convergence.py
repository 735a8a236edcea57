"""Spatial convergence: manufactured solution (P1 and P2 orders), locking under near incompressibility,
and the chosen quadrature degree."""

import math

import dolfinx.fem
import numpy as np
import pytest
import ufl

from liverfx.geometry import rectangle
from liverfx.materials.hyperelastic import LinearElastic, NeoHookean
from liverfx.problem import SolidProblem
from liverfx.solve.stepper import Stepper


def manufactured_error(mode, degree, mesh_size_mm):
    law = LinearElastic(E_Pa=3000.0, poisson=0.3)
    tagged = rectangle(1.0, 0.0, 1.0, 1.0, mesh_size_mm)  # r in [1, 2] keeps the axis out of the way
    problem = SolidProblem(tagged, mode, law, degree=degree)
    x = ufl.SpatialCoordinate(problem.mesh)
    exact = ufl.as_vector([0.01 * ufl.sin(2 * x[1]) * x[0], 0.01 * ufl.cos(x[0]) * x[1] ** 2])
    sigma = law.stress(problem.kinematics.grad(exact))
    if mode == "axisymmetric":  # div in (r, z) with the hoop term
        r = x[0]
        body = -ufl.as_vector([sigma[0, 0].dx(0) + sigma[0, 1].dx(1) + (sigma[0, 0] - sigma[2, 2]) / r,
                               sigma[1, 0].dx(0) + sigma[1, 1].dx(1) + sigma[1, 0] / r])
    else:
        body = -ufl.as_vector([sigma[0, 0].dx(0) + sigma[0, 1].dx(1), sigma[1, 0].dx(0) + sigma[1, 1].dx(1)])
    problem.add_body_force(body)
    exact_function = dolfinx.fem.Function(problem.space)
    exact_function.interpolate(lambda p: np.vstack([0.01 * np.sin(2 * p[1]) * p[0],
                                                    0.01 * np.cos(p[0]) * p[1] ** 2]))
    from liverfx.boundary import prescribe_function
    problem.bcs.append(prescribe_function(problem.space, tagged, ["left", "right", "bottom", "top"],
                                          exact_function))
    Stepper(problem).step_to(1.0)
    u = problem.unknown
    error = problem.integrate(ufl.inner(u - exact, u - exact))
    norm = problem.integrate(ufl.inner(exact, exact))
    return math.sqrt(error / norm)


@pytest.mark.parametrize("mode", ["plane_strain", "axisymmetric"])
@pytest.mark.parametrize("degree", [1, 2])
def test_manufactured_solution_converges_at_the_theoretical_order(mode, degree):
    errors = [manufactured_error(mode, degree, h) for h in (0.25, 0.125)]
    order = math.log(errors[0] / errors[1], 2)
    assert order == pytest.approx(degree + 1, abs=0.3), f"errors {errors}, observed order {order:.2f}"


def smooth_punch_force_N(formulation, degree, mesh_size_mm, quadrature_degree=None, depth_mm=1.0):
    """Axisymmetric neo-Hookean block (r 10 mm, h 10 mm, fixed base) indented on its top by
    u_z = -d exp(-(r/w)^2), w = 2 mm: force (N) on the top face."""
    law = NeoHookean(shear_modulus_Pa=1000.0, bulk_modulus_Pa=1000.0 * 1000.0)  # nu = 0.4995
    tagged = rectangle(0.0, 0.0, 10.0, 10.0, mesh_size_mm)
    problem = SolidProblem(tagged, "axisymmetric", law, degree=degree, formulation=formulation,
                           quadrature_degree=quadrature_degree)
    problem.fix("left", 0)
    problem.fix("bottom", 0)
    problem.fix("bottom", 1)
    profile = problem.prescribe("top", 1)

    def loads(t):
        profile.interpolate(lambda x: -depth_mm * t * np.exp(-(x[0] / 2.0) ** 2))

    stepper = Stepper(problem, update_loads=loads)
    for t in (0.5, 1.0):
        stepper.step_to(t)
    return -problem.reaction_force_N("top", 1)


def test_p1_locks_and_p2_and_mixed_converge_for_nearly_incompressible_indentation():
    sizes = (2.0, 1.0, 0.5)
    forces = {f: [smooth_punch_force_N(*f, h) for h in sizes]
              for f in [("displacement", 1), ("displacement", 2), ("mixed", 2)]}
    reference = forces[("mixed", 2)][-1]
    assert reference > 0
    # Measured (N): P1 -0.0026, 0.0017, 0.0076; P2 0.00617, 0.00578, 0.00567; mixed 0.00571, 0.00564, 0.00564.
    for key, last_change in [(("mixed", 2), 0.005), (("displacement", 2), 0.03)]:
        changes = np.abs(np.diff(forces[key])) / reference
        assert changes[1] < changes[0] and changes[1] < last_change, (key, forces[key])
    assert forces[("displacement", 2)][-1] == pytest.approx(reference, rel=0.01)
    # P1 at the mesh where P2 and mixed agree to 1% is far too stiff and still far from converged (locking).
    p1 = forces[("displacement", 1)]
    assert p1[-1] > 1.2 * reference and abs(p1[-1] - p1[-2]) > 0.2 * reference, forces


def test_results_do_not_change_when_the_quadrature_degree_is_raised():
    chosen = smooth_punch_force_N("displacement", 2, 2.0)
    raised = smooth_punch_force_N("displacement", 2, 2.0, quadrature_degree=8)
    assert chosen == pytest.approx(raised, rel=2e-3)
