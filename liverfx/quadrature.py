"""Values at quadrature points: internal variables of viscous laws live here, not in the FE space.

A :class:`QuadratureStore` fixes one quadrature degree for a mesh; every internal-variable field of every law
bound to the problem uses it, and the problem integrates with the same degree, so the stored values sit exactly
at the points where the residual is evaluated.
"""

from __future__ import annotations

import dolfinx.fem
import numpy as np

from liverfx import _compat
from liverfx.forms import compile_expression


class QuadratureStore:
    def __init__(self, mesh, degree: int):
        self.mesh = mesh
        self.degree = int(degree)
        self.points = _compat.quadrature_points(mesh, self.degree)
        self._spaces: dict[tuple, object] = {}
        self.fields: list[dolfinx.fem.Function] = []

    def space(self, shape: tuple[int, ...] = ()):
        if shape not in self._spaces:
            self._spaces[shape] = _compat.quadrature_space(self.mesh, self.degree, shape)
        return self._spaces[shape]

    def field(self, name: str, shape: tuple[int, ...] = ()) -> dolfinx.fem.Function:
        """A new zero-initialised field; kept in ``fields`` so that checkpoints can find it."""
        function = dolfinx.fem.Function(self.space(shape), name=name)
        self.fields.append(function)
        return function

    def compile(self, ufl_expression):
        return compile_expression(ufl_expression, self.points)

    @staticmethod
    def values(function) -> np.ndarray:
        """(points, components) view of a field's local values (owned and ghost cells)."""
        block = function.function_space.dofmap.index_map_bs
        return function.x.array.reshape(-1, block)

    def evaluate(self, compiled, into) -> np.ndarray:
        _compat.evaluate_into_quadrature(compiled, into)
        return self.values(into)
