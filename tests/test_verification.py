"""The foundation's end-to-end checks: gmsh mesh, UFL form, SNES solve, closed-form answers, ranks agree."""

import math

import pytest
from mpi4py import MPI

from liverfx.verification import lame_radial_displacement_mm, patch_test, thick_cylinder


@pytest.mark.parametrize("mode", ["plane_strain", "axisymmetric"])
@pytest.mark.parametrize("degree", [1, 2])
def test_patch_test_is_exact(mode, degree):
    assert patch_test(mode, degree=degree) < 1e-12


def test_lame_formula_satisfies_its_boundary_conditions():
    # sigma_rr = (lambda + 2 mu) du/dr + lambda u/r must be -p at r = a and 0 at r = b (plane strain).
    a, b, p_Pa, E_Pa, nu = 10.0, 20.0, 500.0, 3000.0, 0.3
    lam = E_Pa * nu / ((1 + nu) * (1 - 2 * nu)) * 1e-6
    mu = E_Pa / (2 * (1 + nu)) * 1e-6
    for r, expected in [(a, -p_Pa * 1e-6), (b, 0.0)]:
        h = 1e-6
        u = lame_radial_displacement_mm(r, a, b, p_Pa, E_Pa, nu)
        du = (lame_radial_displacement_mm(r + h, a, b, p_Pa, E_Pa, nu)
              - lame_radial_displacement_mm(r - h, a, b, p_Pa, E_Pa, nu)) / (2 * h)
        assert (lam + 2 * mu) * du + lam * u / r == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("mode", ["plane_strain", "axisymmetric"])
def test_thick_cylinder_converges_to_lame(mode):
    coarse = thick_cylinder(mode, mesh_size_mm=2.0)
    fine = thick_cylinder(mode, mesh_size_mm=1.0)
    assert fine.newton_iterations == 1  # linear problem: one Newton step
    rate = math.log(coarse.relative_l2_error / fine.relative_l2_error, 2.0)
    # Plane strain: the polygonal inner arc limits P2 to second order; the axisymmetric strip is exact in shape.
    expected_rate = 2.0 if mode == "plane_strain" else 2.5
    assert rate > expected_rate - 0.3
    tolerance = 3e-3 if mode == "plane_strain" else 2e-5
    assert fine.relative_l2_error < tolerance
    assert fine.inner_displacement_mm == pytest.approx(fine.inner_displacement_exact_mm, rel=tolerance)


@pytest.mark.parametrize("mode", ["plane_strain", "axisymmetric"])
def test_all_ranks_give_the_serial_numbers(mode):
    """Each rank solves alone on COMM_SELF; the COMM_WORLD solve must match it (trivially so on one rank)."""
    distributed = thick_cylinder(mode, mesh_size_mm=1.5, comm=MPI.COMM_WORLD)
    alone = thick_cylinder(mode, mesh_size_mm=1.5, comm=MPI.COMM_SELF)
    assert distributed.ranks == MPI.COMM_WORLD.size and alone.ranks == 1
    assert distributed.dofs == alone.dofs
    assert distributed.relative_l2_error == pytest.approx(alone.relative_l2_error, rel=1e-10)
    assert distributed.inner_displacement_mm == pytest.approx(alone.inner_displacement_mm, rel=1e-10)
