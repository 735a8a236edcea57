"""Dirichlet conditions on named facet groups, with values held in fem.Constant so they can change in time."""

from __future__ import annotations

import numpy as np
import dolfinx.fem

from liverfx import _compat


def constant(mesh, value) -> dolfinx.fem.Constant:
    return dolfinx.fem.Constant(mesh, _compat.ScalarType(value))


def fix_component(space, tagged, group: str, component: int, value=0.0):
    """u[component] = value on facet group ``group``; ``value`` a float or a fem.Constant (kept, not copied)."""
    mesh = space.mesh
    facets = tagged.facets(group)
    sub = space.sub(component)
    dofs = dolfinx.fem.locate_dofs_topological(sub, mesh.topology.dim - 1, facets)
    if not isinstance(value, dolfinx.fem.Constant):
        value = constant(mesh, value)
    return dolfinx.fem.dirichletbc(value, dofs, sub)


def prescribe_function(space, tagged, groups: list[str], function: dolfinx.fem.Function):
    """u = ``function`` (a Function on ``space``) on the union of ``groups``."""
    mesh = space.mesh
    facets = np.unique(np.concatenate([tagged.facets(g) for g in groups]))
    dofs = dolfinx.fem.locate_dofs_topological(space, mesh.topology.dim - 1, facets)
    return dolfinx.fem.dirichletbc(function, dofs)


def prescribe_component(space, tagged, group: str, component: int):
    """u[component] = g on ``group``, with g a Function returned to the caller to set (and reset) in time."""
    mesh = space.mesh
    sub = space.sub(component)
    collapsed, _ = sub.collapse()
    values = dolfinx.fem.Function(collapsed)
    dofs = dolfinx.fem.locate_dofs_topological((sub, collapsed), mesh.topology.dim - 1, tagged.facets(group))
    return dolfinx.fem.dirichletbc(values, dofs, sub), values
