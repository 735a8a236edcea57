"""Building blocks of the foundation: the form helper, the SNES wrapper's failure path, tags, parameters."""

import dolfinx.fem
import numpy as np
import pytest
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from liverfx import _compat
from liverfx.forms import compile_form, with_integrals_merged, with_quadrature_degree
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


def test_integrals_over_one_subdomain_with_one_rule_are_merged_into_one_and_assemble_the_same(square):
    V = _compat.function_space(square.mesh, "Lagrange", 2)
    u = dolfinx.fem.Function(V)
    u.interpolate(lambda x: 1.0 + x[0] * x[1])
    ds = ufl.Measure("ds", domain=square.mesh, subdomain_data=square.facet_tags, metadata={"quadrature_degree": 4})
    top = square.facet_tag("top")
    form = u ** 2 * ufl.dx(metadata={"quadrature_degree": 4}) + u * ds(top) + u ** 3 * ds(top) + \
        u * ds(top, metadata={"quadrature_degree": 6})
    merged = with_integrals_merged(form)
    assert [(i.integral_type(), i.metadata()["quadrature_degree"]) for i in merged.integrals()] == \
        [("cell", 4), ("exterior_facet", 4), ("exterior_facet", 6)]
    value = [MPI.COMM_WORLD.allreduce(dolfinx.fem.assemble_scalar(_compat.form(f)), op=MPI.SUM) for f in (form, merged)]
    assert value[1] == pytest.approx(value[0], rel=1e-14)
    alone = u * ds(top)
    assert with_integrals_merged(alone) is alone


COLD_CACHE_SCRIPT = """
import logging, sys
import dolfinx.fem, ufl
from mpi4py import MPI
from liverfx import _compat
from liverfx.forms import compile_expression, compile_form
from liverfx.geometry import rectangle
square = rectangle(0.0, 0.0, 4.0, 3.0, 1.0)
space = _compat.vector_space(square.mesh, 2)   # an element dolfinx compiles outside liverfx's helpers
u = dolfinx.fem.Function(space)
compile_form(ufl.inner(u, u) * ufl.dx, quadrature_degree=2)
compile_expression(ufl.tr(ufl.grad(u)), _compat.interpolation_points(_compat.function_space(square.mesh, "DG", 0)))
logging.info("a user's own INFO line")
logging.warning("a user's own warning")
"""


@pytest.mark.serial
def test_a_cold_form_cache_prints_no_compiler_commands(tmp_path):
    # cffi logs every compiler command through distutils at INFO on the root logger and leaves the root level at
    # INFO: a cold cache printed about ninety lines into the demo
    import os
    import subprocess
    import sys

    environment = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"), LIVERFX_JIT_CACHE=str(tmp_path / "jit"))
    done = subprocess.run([sys.executable, "-c", "import logging; logging.basicConfig(level=logging.INFO)\n"
                           + COLD_CACHE_SCRIPT], env=environment, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert any((tmp_path / "jit").iterdir()), "the forms were not compiled into the cold cache"
    compiler_lines = [line for line in done.stderr.splitlines() if "gcc" in line or "building '" in line]
    assert not compiler_lines, compiler_lines[:5]
    assert "a user's own INFO line" in done.stderr and "a user's own warning" in done.stderr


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


@pytest.mark.parametrize("line_search", ["bt", "basic"])
def test_a_solve_stalled_at_its_round_off_floor_is_converged(square, line_search):
    # Scaled by 1e8 the residual cannot fall below about 1e-7 (its round-off) while snes_atol is 1e-12: SNES then
    # stops at the solution with a failed line search or out of iterations (measured with PETSc 3.18: bt
    # DIVERGED_LINE_SEARCH, basic DIVERGED_MAX_IT)
    V = _compat.function_space(square.mesh, "Lagrange", 1)
    x = ufl.SpatialCoordinate(square.mesh)
    solutions = []
    for scale, rtol in ((1.0, 1e-10), (1e8, 1e-30)):
        u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
        u.x.array[:] = 0.3
        residual = scale * ((u**3 + u - 1.0 - x[0]) * v + ufl.inner(ufl.grad(u), ufl.grad(v))) * ufl.dx
        solver = SNESSolver(residual, u, [], quadrature_degree=4,
                            options={"snes_linesearch_type": line_search, "snes_rtol": rtol, "snes_max_it": 30})
        solver.solve()
        solutions.append(u.x.array.copy())
        assert solver.timings.converged_at_roundoff == (1 if scale > 1.0 else 0)
        if scale > 1.0:
            assert solver.snes.getConvergedReason() in (PETSc.SNES.ConvergedReason.DIVERGED_LINE_SEARCH,
                                                        PETSc.SNES.ConvergedReason.DIVERGED_MAX_IT)
        solver.destroy()
    assert np.allclose(solutions[1], solutions[0], rtol=1e-12, atol=1e-12)


def test_a_solve_that_cycles_above_its_round_off_is_not_excused_by_a_stiff_row_elsewhere(square):
    # Per cell (DG0), sign(u - 0.5) sqrt|u - 0.5| = 0 where x > 2: plain Newton's step from 0.5 + a is -2a
    # (the square root's), so it cycles between 0.5 +- a with the residual sqrt(a) (times the cell's area) for
    # ever; where x < 2 a stiff row, 1e12 (u - 1000), converges at once. The stiff rows make sqrt(n) eps ||J||_inf
    # ||u||_inf above the cycle's residual (5e-3 on this mesh): the round-off floor is judged row by row, and the
    # cycle fails.
    V = _compat.function_space(square.mesh, "DG", 0)
    x = ufl.SpatialCoordinate(square.mesh)
    u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
    stiff = ufl.conditional(ufl.lt(x[0], 2.0), 1.0, 0.0)
    shifted = u - 0.5
    cycle = ufl.sign(shifted) * ufl.sqrt(abs(shifted))
    residual = (stiff * 1e12 * (u - 1000.0) + (1.0 - stiff) * cycle) * v * ufl.dx
    u.interpolate(lambda p: np.full(p.shape[1], 0.5 + 1e-8))
    solver = SNESSolver(residual, u, [], quadrature_degree=2,
                        options={"snes_linesearch_type": "basic", "snes_max_it": 20, "snes_rtol": 1e-30})
    with pytest.raises(SolverDivergedError, match="DIVERGED_MAX_IT"):
        solver.solve()
    b = solver._b
    norm_bound = (b.getSize() ** 0.5 * np.finfo(float).eps * solver._A.norm(PETSc.NormType.NORM_INFINITY)
                  * solver._x.norm(PETSc.NormType.NORM_INFINITY))
    assert 1e-7 < b.norm() < norm_bound  # a norm bound would have accepted it
    assert solver.timings.converged_at_roundoff == 0
    solver.destroy()


def test_a_symmetric_jacobian_is_recognised_and_factorised_by_cholesky_to_the_same_solution(square):
    # The residual of a potential, (u^3 + u - f) v + grad u . grad v, has a symmetric Jacobian (assembled at the
    # probe's random state, where the cubic term's 3 u^2 is not zero); with an advection term u_x v it has not.
    V = _compat.function_space(square.mesh, "Lagrange", 1)
    x = ufl.SpatialCoordinate(square.mesh)
    solutions = {}
    for advection in (0.0, 0.5):
        for symmetric_factorisation in ((False, True) if advection == 0.0 else (False,)):
            u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
            residual = ((u**3 + u - 1.0 - x[0]) * v + ufl.inner(ufl.grad(u), ufl.grad(v))
                        + advection * u.dx(0) * v) * ufl.dx
            solver = SNESSolver(residual, u, [], quadrature_degree=4)
            symmetric = solver.jacobian_is_symmetric(amplitude=0.1)
            assert symmetric == (advection == 0.0)
            assert np.all(u.x.array == 0.0), "the probe restores the unknown"
            if symmetric:
                solver.factorise_symmetric(symmetric_factorisation)
                kind = solver.snes.getKSP().getPC().getType()
                assert kind == ("cholesky" if symmetric_factorisation else "lu")
            solver.solve()
            solutions[advection, symmetric_factorisation] = u.x.array.copy()
            solver.destroy()
    assert np.allclose(solutions[0.0, True], solutions[0.0, False], rtol=1e-10, atol=1e-12)
    assert not np.allclose(solutions[0.5, False], solutions[0.0, False], rtol=1e-3)

    # A Jacobian that turns unsymmetric after the probe (a friction coefficient set later, say) is caught when
    # it is assembled: the solve goes on with LU and Newton keeps its quadratic convergence.
    iterations = {}
    for probe_first in (False, True):
        u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
        advection = dolfinx.fem.Constant(square.mesh, 0.0)
        residual = ((u**3 + u - 1.0 - x[0]) * v + ufl.inner(ufl.grad(u), ufl.grad(v))
                    + advection * u.dx(0) * v) * ufl.dx
        solver = SNESSolver(residual, u, [], quadrature_degree=4)
        if probe_first:
            assert solver.jacobian_is_symmetric(amplitude=0.1)
            solver.factorise_symmetric(True)
        advection.value = 0.5
        iterations[probe_first] = solver.solve()
        assert np.allclose(u.x.array, solutions[0.5, False], rtol=1e-10, atol=1e-12)
        assert solver.snes.getKSP().getPC().getType() == "lu" and not solver.symmetric_factorisation
        assert solver.timings.unsymmetric_jacobians == (1 if probe_first else 0)
        solver.destroy()
    assert iterations[True] == iterations[False]

    # A factorisation PETSc was told about stays: a pc_ or mat_mumps_ option given (the latter would be lost by
    # a new factor object: the solver releases its options after the first solve), or a pc_type in the database.
    database = PETSc.Options()
    database.setValue("chosen_pc_type", "lu")
    for options, prefix in (({"pc_type": "lu"}, None), ({"mat_mumps_icntl_14": 50}, None), ({}, "chosen_")):
        u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
        solver = SNESSolver((u - 2.0) * v * ufl.dx, u, [], quadrature_degree=2, options=options, prefix=prefix)
        solver.factorise_symmetric(True)
        assert solver.snes.getKSP().getPC().getType() == "lu" and not solver.symmetric_factorisation, options
        solver.destroy()
    database.delValue("chosen_pc_type")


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


def test_a_solve_can_use_another_line_search_and_the_solvers_own_comes_back(square):
    # A Jacobian of the wrong sign points Newton uphill: backtracking finds no decrease (DIVERGED_LINE_SEARCH),
    # the critical-point search follows the line to where the energy along it is stationary, away from the
    # root, and stops on the divergence tolerance (measured with PETSc 3.18): which search ran shows in the reason.
    V = _compat.function_space(square.mesh, "DG", 0)
    u, v, du = dolfinx.fem.Function(V), ufl.TestFunction(V), ufl.TrialFunction(V)
    solver = SNESSolver((u - 2.0) * v * ufl.dx, u, [], jacobian=-du * v * ufl.dx, quadrature_degree=2,
                        options={"snes_linesearch_type": "bt", "snes_max_it": 30})
    reasons = []
    for line_search in (None, "cp", None, "bt"):
        u.x.array[:] = 6.0
        with pytest.raises(SolverDivergedError) as failure:
            solver.solve(line_search=line_search)
        reasons.append(failure.value.reason_name)
    assert reasons == ["DIVERGED_LINE_SEARCH", "DIVERGED_DTOL", "DIVERGED_LINE_SEARCH", "DIVERGED_LINE_SEARCH"]
    # both SNES gave their options back after their first solve
    assert not [name for name in PETSc.Options().getAll() if name.startswith(solver.prefix)]
    with pytest.raises(ValueError, match="line search 'steepest': not one of basic, bt, l2, cp"):
        solver.solve(line_search="steepest")
    solver.destroy()


def test_another_line_search_keeps_the_options_found_under_the_prefix(square):
    # An option that only the database holds (as PETSC_OPTIONS would put it there), and that liverfx's defaults
    # do not name, reaches the other SNES too: here a limit of 2 residual evaluations, too few to converge in.
    database = PETSc.Options()
    database.setValue("outside_snes_max_funcs", 2)
    V = _compat.function_space(square.mesh, "Lagrange", 1)
    u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
    solver = SNESSolver((u**3 - 8.0) * v * ufl.dx, u, [], quadrature_degree=4, prefix="outside_")
    database.delValue("outside_snes_max_funcs")
    for line_search in (None, "cp"):
        u.x.array[:] = 1.0
        with pytest.raises(SolverDivergedError, match="DIVERGED_FUNCTION_COUNT"):
            solver.solve(line_search=line_search)
    solver.destroy()


def test_another_line_search_gives_mumps_its_options_at_its_first_factorisation(square, capfd):
    # MUMPS reads its options when the first solve factorises, after the SNES was set up: ICNTL(4) = 2 makes it
    # print its statistics then (on the rank that hosts it).
    V = _compat.function_space(square.mesh, "Lagrange", 1)
    u, v = dolfinx.fem.Function(V), ufl.TestFunction(V)
    solver = SNESSolver((u**3 - 8.0) * v * ufl.dx, u, [], quadrature_degree=4,
                        options={"snes_linesearch_type": "bt", "mat_mumps_icntl_4": 2})
    u.x.array[:] = 1.0
    capfd.readouterr()
    solver.solve(line_search="cp")
    printed = "ICNTL" in capfd.readouterr().out
    assert MPI.COMM_WORLD.allreduce(printed, op=MPI.LOR)
    assert np.allclose(u.x.array, 2.0)
    solver.destroy()
