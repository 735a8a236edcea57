"""Running gmsh on one rank and turning its model into a distributed dolfinx mesh with named tags."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from mpi4py import MPI

from liverfx import _compat

GMSH_RANK = 0

#: Meshes built with gmsh in this process (every rank counts each build): a prepared model evaluated again must
#: not add to it (tests/test_model.py).
gmsh_builds = {"count": 0}


@dataclass
class TaggedMesh:
    """A dolfinx mesh with its cell and facet tags and the names of its physical groups.

    Lengths are in mm. ``cell_names``/``facet_names`` map a physical-group name to its tag value, the same on
    every rank. ``info`` holds builder-specific figures (node and cell counts, parameters).
    """

    mesh: object
    cell_tags: object
    facet_tags: object
    cell_names: dict[str, int]
    facet_names: dict[str, int]
    info: dict = field(default_factory=dict)
    #: names that stand for a union of facet groups, e.g. ``{"top": ("top_inner", "top_outer")}``
    facet_aliases: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def facet_tag(self, name: str) -> int | tuple[int, ...]:
        """The tag of group ``name``; for an alias the tuple of its groups' tags (``ds`` accepts both)."""
        if name in self.facet_aliases:
            return tuple(self.facet_tag(part) for part in self.facet_aliases[name])
        try:
            return self.facet_names[name]
        except KeyError:
            known = sorted(self.facet_names) + sorted(self.facet_aliases)
            raise KeyError(f"no facet group {name!r}; this mesh has {known}") from None

    def facets(self, name) -> np.ndarray:
        """Local indices of the facets in physical group ``name`` (an alias or a tuple of names: their union)."""
        names = (name,) if isinstance(name, str) else tuple(name)
        if not names:
            raise KeyError("facets() needs at least one group name")
        tags = []
        for part in names:
            tag = self.facet_tag(part)
            tags.extend(tag if isinstance(tag, tuple) else (tag,))
        if len(tags) == 1:
            return self.facet_tags.find(tags[0])
        return np.unique(np.concatenate([self.facet_tags.find(tag) for tag in tags])).astype(np.int32)

    def cells(self, name: str) -> np.ndarray:
        try:
            tag = self.cell_names[name]
        except KeyError:
            raise KeyError(f"no cell group {name!r}; this mesh has {sorted(self.cell_names)}") from None
        return self.cell_tags.find(tag)


@contextlib.contextmanager
def _gmsh_session():
    """gmsh initialised for the duration, quiet and single-threaded (deterministic), and left as it was found."""
    import gmsh

    started_here = not _compat.gmsh_is_initialized(gmsh)
    if started_here:
        gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.option.setNumber("General.NumThreads", 1)
    try:
        yield gmsh
    finally:
        if started_here:
            gmsh.finalize()


def _physical_names(gmsh, dim: int) -> dict[str, int]:
    names = {}
    for group_dim, tag in gmsh.model.getPhysicalGroups(dim):
        name = gmsh.model.getPhysicalName(group_dim, tag)
        if not name:
            raise ValueError(f"gmsh physical group (dim {group_dim}, tag {tag}) has no name: name every group")
        names[name] = tag
    return names


def write_msh(name: str, build: Callable, path) -> dict:
    """Run ``build(gmsh)`` in this process and write the meshed model to ``path`` (.msh, through a temporary file
    and a rename: never half-written); returns its figures."""
    from pathlib import Path

    from liverfx.filesystem import publish

    path = Path(path)
    temporary = path.with_name(f".{path.stem}.partial{path.suffix}")  # gmsh picks the format by the suffix
    with _gmsh_session() as gmsh:
        gmsh.model.add(name)
        try:
            info = dict(build(gmsh) or {})
            info.setdefault("gmsh_nodes", int(len(gmsh.model.mesh.getNodes()[0])))
            gmsh.write(str(temporary))
            publish(temporary, path)
        finally:
            temporary.unlink(missing_ok=True)
            gmsh.model.remove()
    return info


def build_with_gmsh(name: str, build: Callable, comm=MPI.COMM_WORLD, gdim: int = 2,
                    cell_owners=None) -> TaggedMesh:
    """Run ``build(gmsh)`` on rank 0, mesh the model, and distribute it over ``comm`` (to ``cell_owners``, by
    gmsh's cell order, when given on rank 0: a checkpoint's distribution; see ``_compat.model_to_mesh``).

    ``build`` creates the geometry, names every physical group, generates the mesh and returns a dict of figures
    for ``TaggedMesh.info``. Other ranks never touch gmsh.
    """
    gmsh_builds["count"] += 1
    info: dict = {}
    cell_names: dict[str, int] = {}
    facet_names: dict[str, int] = {}
    error = None
    with contextlib.ExitStack() as stack:
        if comm.rank == GMSH_RANK:
            gmsh = stack.enter_context(_gmsh_session())
            gmsh.model.add(name)
            try:
                info = dict(build(gmsh) or {})
                cell_names = _physical_names(gmsh, gdim)
                facet_names = _physical_names(gmsh, gdim - 1)
                node_tags, _, _ = gmsh.model.mesh.getNodes()
                info.setdefault("gmsh_nodes", int(len(node_tags)))
            except Exception as exc:  # reported on every rank below, so no rank hangs in model_to_mesh
                error = f"{name}: gmsh builder failed: {exc}"
        error = comm.bcast(error, root=GMSH_RANK)
        if error:
            if comm.rank == GMSH_RANK:
                gmsh.model.remove()
            raise RuntimeError(error)
        model = gmsh.model if comm.rank == GMSH_RANK else None
        mesh, cell_tags, facet_tags = _compat.model_to_mesh(model, comm, GMSH_RANK, gdim, cell_owners)
        if comm.rank == GMSH_RANK:
            gmsh.model.remove()
    info, cell_names, facet_names = comm.bcast((info, cell_names, facet_names), root=GMSH_RANK)
    mesh.name = name
    tdim = mesh.topology.dim
    mesh.topology.create_connectivity(tdim - 1, tdim)
    info["cells"] = int(comm.allreduce(mesh.topology.index_map(tdim).size_local, op=MPI.SUM))
    info["vertices"] = int(comm.allreduce(mesh.topology.index_map(0).size_local, op=MPI.SUM))
    return TaggedMesh(mesh, cell_tags, facet_tags, cell_names, facet_names, info)
