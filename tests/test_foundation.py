"""Building blocks of the foundation: the form helper, the SNES wrapper's failure path, tags, parameters."""

import dolfinx.fem
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from liverfx import _compat
from liverfx.forms import compile_form, with_quadrature_degree
from liverfx.geometry import rectangle
from liverfx.materials.hyperelastic import LinearElastic, MooneyRivlin5
from liverfx.solve.snes import SNESSolver, SolverDivergedError


@pytest.fixture(scope="module")
def square():
    return rectangle(0.0, 0.0, 4.0, 3.0, 1.0)


def test_rectangle_has_named_groups_and_structured_counts():
    tagged = rectangle(-30.0, 0.0, 60.0, 60.0, 6.0, structured_cells=(10, 10))
    assert tagged.info["cells"] == 200 and tagged.info["vertices"] == 121  # Kobayashi's slab mesh
    assert set(tagged.facet_names) == {"left", "right", "bottom", "top"}
    assert set(tagged.cell_names) == {"tissue"}
    local = len(tagged.facets("top"))
    assert MPI.COMM_WORLD.allreduce(local) >= 10
    with pytest.raises(KeyError, match="no facet group 'front'"):
        tagged.facets("front")


def test_every_integral_gets_an_explicit_degree(square):
    V = _compat.function_space(square.mesh, "Lagrange", 1)
    u = dolfinx.fem.Function(V)
    form = u * u * ufl.dx + u * ufl.dx(metadata={"quadrature_degree": 7})
    degrees = sorted(i.metadata()["quadrature_degree"] for i in with_quadrature_degree(form, 3).integrals())
    assert degrees == [3, 7]
    with pytest.raises(ValueError, match="has no quadrature degree"):
        with_quadrature_degree(u * ufl.dx, None)
    with pytest.raises(ValueError, match="has no quadrature degree"):
        compile_form(u * u * ufl.dx)


def test_failed_solve_raises_with_the_step_name(square):
    # u^2 + 1 = 0 has no real root: Newton cannot converge, and the error must say which step failed.
    V = _compat.function_space(square.mesh, "Lagrange", 1)
    u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
    u.x.array[:] = 0.3
    solver = SNESSolver((u * u + 1.0) * v * ufl.dx, u, [], quadrature_degree=2, options={"snes_max_it": 5})
    with pytest.raises(SolverDivergedError, match=r"step 7 at t = 1.5 s: SNES did not converge") as failure:
        solver.solve(label="step 7 at t = 1.5 s")
    assert failure.value.reason < 0 and failure.value.iterations > 0
    solver.destroy()


def test_options_prefix_overrides_defaults(square):
    V = _compat.function_space(square.mesh, "Lagrange", 1)
    u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
    solver = SNESSolver((u - 2.0) * v * ufl.dx, u, [], quadrature_degree=2, prefix="probe_",
                        options={"snes_max_it": 3, "ksp_type": "cg", "pc_type": "jacobi", "ksp_rtol": 1e-14})
    assert solver.snes.getTolerances()[3] == 3  # (rtol, atol, stol, max_it)
    assert solver.snes.getKSP().getType() == "cg"
    solver.solve()
    assert np.allclose(u.x.array, 2.0)
    solver.destroy()


def test_parameters_are_checked_at_construction():
    with pytest.raises(ValueError, match="poisson = 0.5 is outside"):
        LinearElastic(E_Pa=1000.0, poisson=0.5)
    with pytest.raises(ValueError, match="missing parameter bulk_modulus_Pa"):
        MooneyRivlin5(C10_Pa=1.0, C01_Pa=1.0)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['C10'\]"):
        MooneyRivlin5(C10=1.0, C01_Pa=1.0, bulk_modulus_Pa=1.0)
    with pytest.raises(TypeError, match="must be a number"):
        LinearElastic(E_Pa="1 kPa", poisson=0.3)
