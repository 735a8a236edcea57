"""Two constitutive laws on one mesh: ``inner`` on the cells of one group (the vena cava), ``outer`` elsewhere.

:class:`~liverfx.problem.SolidProblem` takes a single law. :class:`CellwiseLaw` is one: its stress is

    P = chi P_inner(H) + (1 - chi) P_outer(H),

with chi the DG0 indicator of the group's cells (exactly 0 or 1 in each cell, so the blend selects one law per cell
and the residual int P : grad v is the sum of the two laws' integrals over their own cells). Viscous laws keep their
internal variables: each part binds its own state to the problem's quadrature store, and the wrapper's state
prepares, commits and rolls back both. Both parts are evaluated at every quadrature point (the store has one set
of fields over the whole mesh); the values of a part outside its cells are computed and multiplied by zero.

Fields of the inner part's state are renamed ``inclusion_<name>``: the two parts of one law class would otherwise
create fields of the same name, which checkpoints refuse.
"""

from __future__ import annotations

import dolfinx.fem
import numpy as np

from liverfx import _compat

INNER_FIELD_PREFIX = "inclusion_"


class CellwiseLaw:
    """``inner`` on the cells of group ``cell_group`` of ``tagged`` (a TaggedMesh), ``outer`` on the rest.

    Both laws must agree on ``finite_strain``. The law has ``plane_stress_out_of_plane`` when both parts have it
    (each cell takes its own law's closed form), and ``bind`` when either part has internal variables. Reference
    stiffnesses (``shear_modulus_MPa``, for contact penalties and the like) are the outer law's: it is the tissue.
    """

    name = "cellwise"

    def __init__(self, tagged, cell_group: str, inner, outer):
        inner_finite = bool(getattr(inner, "finite_strain", True))
        outer_finite = bool(getattr(outer, "finite_strain", True))
        if inner_finite != outer_finite:
            raise ValueError(f"cellwise law: the inner law {inner!r} has finite_strain = {inner_finite} and the "
                             f"outer law {outer!r} {outer_finite}; both parts must use the same strain measure")
        self.cell_group, self.inner, self.outer = cell_group, inner, outer
        self.finite_strain = outer_finite
        mesh = tagged.mesh
        space = _compat.function_space(mesh, "DG", 0)
        self._indicator = dolfinx.fem.Function(space, name=f"{cell_group}_indicator")
        cells = np.asarray(tagged.cells(cell_group), dtype=np.int32)
        tdim = mesh.topology.dim
        mesh.topology.create_connectivity(tdim, tdim)  # dolfinx 0.9 needs cell-to-cell for locating cell dofs
        dofs = dolfinx.fem.locate_dofs_topological(space, tdim, cells)
        self._indicator.x.array[dofs] = 1.0
        self._indicator.x.scatter_forward()  # ghost cells take their owner's value
        local = int(np.count_nonzero(self._indicator.x.array[:space.dofmap.index_map.size_local] > 0.5))
        self.inner_cells = mesh.comm.allreduce(local)
        if self.inner_cells == 0:
            raise ValueError(f"cellwise law: cell group {cell_group!r} has no cells")
        if hasattr(inner, "plane_stress_out_of_plane") and hasattr(outer, "plane_stress_out_of_plane"):
            self.plane_stress_out_of_plane = self._plane_stress_out_of_plane
        if hasattr(inner, "bind") or hasattr(outer, "bind"):
            self.bind = self._bind

    @property
    def indicator(self) -> dolfinx.fem.Function:
        """The DG0 function that is 1 on the inner cells and 0 elsewhere."""
        return self._indicator

    @property
    def shear_modulus_MPa(self) -> float:
        return self.outer.shear_modulus_MPa

    def use_constants(self, mesh) -> None:
        self.inner.use_constants(mesh)
        self.outer.use_constants(mesh)

    def blend(self, inner_value, outer_value):
        chi = self._indicator
        return chi * inner_value + (1.0 - chi) * outer_value

    def stress(self, H):
        return self.blend(self.inner.stress(H), self.outer.stress(H))

    def _plane_stress_out_of_plane(self, in_plane_trace):
        return self.blend(self.inner.plane_stress_out_of_plane(in_plane_trace),
                          self.outer.plane_stress_out_of_plane(in_plane_trace))

    def _bind(self, store, dt):
        return CellwiseState(self, store, dt)

    def __repr__(self) -> str:
        return f"CellwiseLaw({self.cell_group!r}: {self.inner!r}; elsewhere {self.outer!r})"


class CellwiseState:
    """The internal variables of both parts (a stateless part is evaluated from its law)."""

    def __init__(self, law: CellwiseLaw, store, dt):
        self.law = law
        before = len(store.fields)
        self.inner = law.inner.bind(store, dt) if hasattr(law.inner, "bind") else None
        for function in store.fields[before:]:
            function.name = INNER_FIELD_PREFIX + function.name
        self.outer = law.outer.bind(store, dt) if hasattr(law.outer, "bind") else None

    def _parts(self):
        return [state for state in (self.inner, self.outer) if state is not None]

    def stress(self, H):
        inner = self.inner.stress(H) if self.inner is not None else self.law.inner.stress(H)
        outer = self.outer.stress(H) if self.outer is not None else self.law.outer.stress(H)
        return self.law.blend(inner, outer)

    def prepare(self, t_next_s: float) -> None:
        for state in self._parts():
            if hasattr(state, "prepare"):
                state.prepare(t_next_s)

    def commit(self, t_s: float) -> None:
        for state in self._parts():
            state.commit(t_s)

    def rollback(self) -> None:
        for state in self._parts():
            if hasattr(state, "rollback"):
                state.rollback()

    def reset(self) -> None:
        for state in self._parts():
            state.reset()

    # -- checkpointing (liverfx.checkpoint) -------------------------------------------------------------------
    def state(self) -> dict:
        result: dict = {"kind": "cellwise"}
        for key, state in (("inner", self.inner), ("outer", self.outer)):
            if state is not None:
                result[key] = state.state()
        return result

    def load_state(self, state: dict) -> None:
        kind = str(np.asarray(state.get("kind", "")))
        expected = {key for key, part in (("inner", self.inner), ("outer", self.outer)) if part is not None}
        present = {key for key in ("inner", "outer") if key in state}
        if kind != "cellwise" or present != expected:
            raise ValueError(f"cellwise state: kind = {kind!r} with parts {sorted(present)} does not match this "
                             f"law's 'cellwise' with parts {sorted(expected)}")
        for key in sorted(expected):
            getattr(self, key).load_state(state[key])
