"""Every difference between the dolfinx versions liverfx supports, bridged in one place.

Debian 12 ships dolfinx 0.5.2 (UFL 2022.2, PETSc 3.18); Debian 13 ships dolfinx 0.9.0 (UFL 2024.2, basix.ufl
elements, PETSc 3.22). Each difference is detected once, by feature (``hasattr``/``try``), never by comparing
version strings, so that a third version only needs the detection here to change. No other module of liverfx
may branch on the dolfinx version; they call the functions below instead.
"""

from __future__ import annotations

import inspect
import typing

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.geometry
import dolfinx.io
import numpy as np
import ufl
from petsc4py import PETSc

try:  # dolfinx >= 0.5 keeps the gmsh bridge in dolfinx.io.gmshio
    from dolfinx.io import gmshio as _gmshio
except ImportError as error:  # pragma: no cover - both supported versions have it
    raise ImportError("liverfx needs dolfinx.io.gmshio (dolfinx >= 0.5)") from error

try:  # basix.ufl elements replaced ufl.FiniteElement/VectorElement (dolfinx >= 0.7)
    import basix.ufl as _basix_ufl
except ImportError:
    _basix_ufl = None

DOLFINX_VERSION: str = dolfinx.__version__
ScalarType = PETSc.ScalarType

_HAS_FUNCTIONSPACE_FACTORY = hasattr(dolfinx.fem, "functionspace")
_USE_BASIX_ELEMENTS = _basix_ufl is not None and not hasattr(ufl, "VectorElement")


# --- function spaces ----------------------------------------------------------------------------------------------

def _cell(mesh):
    return mesh.ufl_domain().ufl_cell()


def _element(mesh, family: str, degree: int, shape: tuple[int, ...] = ()):
    """A UFL-ready element for ``mesh``; ``shape`` () is scalar, (n,) a vector, (m, n) a tensor."""
    if _USE_BASIX_ELEMENTS:
        if family == "Quadrature":
            return _basix_ufl.quadrature_element(mesh.basix_cell(), value_shape=shape, degree=degree)
        return _basix_ufl.element(family, mesh.basix_cell(), degree, shape=shape if shape else None)
    cell = _cell(mesh)
    extra = {"quad_scheme": "default"} if family == "Quadrature" else {}
    if shape == ():
        return ufl.FiniteElement(family, cell, degree, **extra)
    if len(shape) == 1:
        return ufl.VectorElement(family, cell, degree, dim=shape[0], **extra)
    return ufl.TensorElement(family, cell, degree, shape=shape, **extra)


def _space(mesh, element):
    if _HAS_FUNCTIONSPACE_FACTORY:
        return dolfinx.fem.functionspace(mesh, element)
    return dolfinx.fem.FunctionSpace(mesh, element)


def function_space(mesh, family: str, degree: int, shape: tuple[int, ...] = ()):
    """Lagrange/DG space of ``degree`` with value ``shape`` on ``mesh``."""
    return _space(mesh, _element(mesh, family, degree, shape))


def vector_space(mesh, degree: int, family: str = "Lagrange"):
    """Vector-valued space with one component per geometric dimension."""
    return function_space(mesh, family, degree, (mesh.geometry.dim,))


def mixed_space(mesh, parts: typing.Sequence[tuple[str, int, tuple[int, ...]]]):
    """Mixed space from ``[(family, degree, shape), ...]`` (for example displacement-pressure)."""
    elements = [_element(mesh, family, degree, shape) for family, degree, shape in parts]
    if _USE_BASIX_ELEMENTS:
        return _space(mesh, _basix_ufl.mixed_element(elements))
    return _space(mesh, ufl.MixedElement(elements))


def quadrature_space(mesh, degree: int, shape: tuple[int, ...] = ()):
    """Space of values at the quadrature points of ``degree`` (internal variables of viscous laws)."""
    return _space(mesh, _element(mesh, "Quadrature", degree, shape))


def interpolation_points(space) -> np.ndarray:
    """Reference points at which ``space`` interpolates (a method in 0.5, a property later)."""
    points = space.element.interpolation_points
    return points() if callable(points) else points


def quadrature_points(mesh, degree: int) -> np.ndarray:
    """Reference points of the default quadrature rule of ``degree``: those of a quadrature space of that degree
    and of every ``dx`` integral with ``quadrature_degree`` = degree (0.5's quadrature elements have no basix
    element to ask, so the rule is asked from basix directly in both versions)."""
    import basix

    cell = getattr(basix.CellType, mesh.topology.cell_type.name)
    points, _ = basix.make_quadrature(cell, degree)
    return np.asarray(points)


def _cell_dofs(space) -> np.ndarray:
    """(cells incl. ghosts, dofs per cell) array of the space's dofmap (an AdjacencyList in 0.5)."""
    dof_list = space.dofmap.list
    array = dof_list.array if hasattr(dof_list, "array") and not isinstance(dof_list, np.ndarray) else dof_list
    array = np.asarray(array)
    num_cells = space.mesh.topology.index_map(space.mesh.topology.dim).size_local + \
        space.mesh.topology.index_map(space.mesh.topology.dim).num_ghosts
    return array.reshape(num_cells, -1)


def vertices_and_cells(mesh) -> tuple[np.ndarray, np.ndarray]:
    """(points (n, gdim), cells (m, vertices per cell)) of this rank's part of ``mesh``, ghosts included: the
    mesh as another code reads it (the points are a P1 space's dofs, so each appears once)."""
    space = function_space(mesh, "Lagrange", 1)
    points = space.tabulate_dof_coordinates()[:, :mesh.geometry.dim]
    return np.asarray(points), _cell_dofs(space)


def evaluate_into_quadrature(compiled_expression, function) -> None:
    """Set a quadrature-space ``function`` to ``compiled_expression`` at its points, on owned and ghost cells.

    0.5 cannot interpolate into quadrature spaces, so both versions evaluate the expression per cell and place
    the values by the dofmap; ghost cells are evaluated too, from ghost-updated coefficients, so no scatter is
    needed afterwards.
    """
    space = function.function_space
    mesh = space.mesh
    dofs = _cell_dofs(space)
    cells = np.arange(dofs.shape[0], dtype=np.int32)
    if "mesh" in inspect.signature(compiled_expression.eval).parameters:
        values = compiled_expression.eval(mesh, cells)
    else:
        values = compiled_expression.eval(cells)
    block = space.dofmap.index_map_bs
    function.x.array.reshape(-1, block)[dofs.ravel()] = np.asarray(values).reshape(-1, block)


# --- forms and the JIT ----------------------------------------------------------------------------------------------

_FORM_PARAMETERS = inspect.signature(dolfinx.fem.form).parameters
_JIT_KEYWORD = "jit_options" if "jit_options" in _FORM_PARAMETERS else "jit_params"
_FFCX_KEYWORD = "form_compiler_options" if "form_compiler_options" in _FORM_PARAMETERS else "form_compiler_params"


def form(ufl_form, *, form_compiler_options: dict | None = None, jit_options: dict | None = None):
    """``dolfinx.fem.form`` with the option keywords of the installed version."""
    kwargs = {_FFCX_KEYWORD: dict(form_compiler_options or {}), _JIT_KEYWORD: dict(jit_options or {})}
    return dolfinx.fem.form(ufl_form, **kwargs)


def expression(ufl_expression, points: np.ndarray, *, jit_options: dict | None = None):
    """``dolfinx.fem.Expression`` with the JIT option keyword of the installed version."""
    parameters = inspect.signature(dolfinx.fem.Expression).parameters
    keyword = "jit_options" if "jit_options" in parameters else "jit_params"
    return dolfinx.fem.Expression(ufl_expression, points, **{keyword: dict(jit_options or {})})


# --- PETSc vectors and Dirichlet lifting --------------------------------------------------------------------------

def petsc_vec(function) -> PETSc.Vec:
    """The PETSc vector that shares memory with ``function``'s dof array."""
    x = function.x
    if hasattr(x, "petsc_vec"):
        return x.petsc_vec
    return function.vector


_LIFTING_SCALE_KEYWORD = (
    "alpha" if "alpha" in inspect.signature(dolfinx.fem.petsc.apply_lifting).parameters else "scale")


def apply_lifting(b: PETSc.Vec, bilinear_forms: list, bcs: list, x0: list, scale: float) -> None:
    """b -= scale * A (g - x0) for each Dirichlet condition (keyword ``scale`` in 0.5, ``alpha`` later)."""
    dolfinx.fem.petsc.apply_lifting(b, bilinear_forms, bcs=bcs, x0=x0, **{_LIFTING_SCALE_KEYWORD: scale})


def set_bc(b: PETSc.Vec, bcs: list, x0: PETSc.Vec | None, scale: float) -> None:
    """b[bc dofs] = scale * (g - x0)."""
    dolfinx.fem.petsc.set_bc(b, bcs, x0, scale)


# --- meshes ------------------------------------------------------------------------------------------------------------

def _owner_partitioner(comm, cell_owners):
    """A graph partitioner (dolfinx's signature) that gives each cell the owner ``cell_owners[i]`` (its input
    index i; the array on the rank that holds the cells), or SCOTCH's owner without one, and ghosts it on the
    owners of its facet neighbours. The same owners then give the same distribution and local numbering, which
    is what a restart from a checkpoint needs (SCOTCH alone swaps its parts' numbers between builds)."""
    import dolfinx.cpp.graph
    import dolfinx.graph
    from mpi4py import MPI

    scotch = dolfinx.graph.partitioner_scotch(0.025, 0)

    def partition(graph_comm, parts: int, graph, ghosting: bool):
        offsets, links = np.asarray(graph.offsets), np.asarray(graph.array, dtype=np.int64)
        nodes = offsets.size - 1
        start = comm.exscan(nodes) or 0
        if not comm.allreduce(cell_owners is not None, op=MPI.LOR):  # SCOTCH is collective: all ranks or none
            owners = np.asarray(scotch(graph_comm, parts, graph, False).array, dtype=np.int32)
        else:
            owners = np.asarray([] if cell_owners is None else cell_owners[start:start + nodes], dtype=np.int32)
            if owners.size != nodes:
                raise ValueError(f"cell owners: {owners.size} for the {nodes} cells on rank {comm.rank}")
        if not ghosting:
            return dolfinx.cpp.graph.AdjacencyList_int32(owners, np.arange(nodes + 1, dtype=np.int32))
        node = np.repeat(np.arange(nodes), np.diff(offsets))
        local = bool(np.all((links >= start) & (links < start + nodes)))
        if comm.allreduce(local, op=MPI.LAND):  # gmsh's cells all on one rank: no owner needs sending
            neighbour_owner = owners[links - start]
        else:
            neighbour_owner = np.concatenate(comm.allgather(owners))[links]
        foreign = neighbour_owner != owners[node]
        pairs = np.unique(np.column_stack([node[foreign], neighbour_owner[foreign]]), axis=0).reshape(-1, 2)
        ghosts = np.bincount(pairs[:, 0], minlength=nodes)
        new_offsets = np.concatenate([[0], np.cumsum(1 + ghosts)]).astype(np.int32)
        destinations = np.empty(new_offsets[-1], dtype=np.int32)
        destinations[new_offsets[:-1]] = owners  # the owner first, then the ranks that ghost the cell
        rank_in_node = np.arange(pairs.shape[0]) - np.concatenate([[0], np.cumsum(ghosts)])[pairs[:, 0]]
        destinations[new_offsets[pairs[:, 0]] + 1 + rank_in_node] = pairs[:, 1]
        return dolfinx.cpp.graph.AdjacencyList_int32(destinations, new_offsets)

    return partition


def model_to_mesh(model, comm, rank: int, gdim: int, cell_owners=None):
    """(mesh, cell_tags, facet_tags) from the gmsh model that lives on ``rank``. On several ranks the cells go
    to ``cell_owners`` (by gmsh's cell order, the array on ``rank``; a checkpoint's, to restart on the same
    distribution) or to SCOTCH's parts.

    The cells on the far side of every shared facet are ghosted in both versions (0.5's default; 0.9 ghosts
    nothing unless asked), so that interior-facet integrals (``dS`` over an inclusion wall) are complete in
    parallel.
    """
    if comm.size == 1:
        result = _gmshio.model_to_mesh(model, comm, rank, gdim=gdim)
    elif "partitioner" in inspect.signature(_gmshio.model_to_mesh).parameters:
        partitioner = dolfinx.mesh.create_cell_partitioner(_owner_partitioner(comm, cell_owners),
                                                           dolfinx.mesh.GhostMode.shared_facet)
        result = _gmshio.model_to_mesh(model, comm, rank, gdim=gdim, partitioner=partitioner)
    else:
        # 0.5's model_to_mesh takes no partitioner: its call of create_mesh is given one for the duration
        partitioner = dolfinx.mesh.create_cell_partitioner(_owner_partitioner(comm, cell_owners))
        create_mesh = _gmshio.create_mesh
        _gmshio.create_mesh = lambda *args, **kwargs: create_mesh(*args, partitioner=partitioner, **kwargs)
        try:
            result = _gmshio.model_to_mesh(model, comm, rank, gdim=gdim)
        finally:
            _gmshio.create_mesh = create_mesh
    if isinstance(result, tuple):
        return result[0], result[1], result[2]
    return result.mesh, result.cell_tags, result.facet_tags  # dolfinx >= 0.10 returns a MeshData


def owned_original_cells(mesh) -> np.ndarray:
    """The input (gmsh) indices of the cells this rank owns."""
    count = mesh.topology.index_map(mesh.topology.dim).size_local
    return np.asarray(mesh.topology.original_cell_index[:count], dtype=np.int64)


def gmsh_is_initialized(gmsh) -> bool:
    """gmsh >= 4.9 can tell; Debian 12's 4.8 cannot, and there liverfx assumes it owns the gmsh session."""
    if hasattr(gmsh, "isInitialized"):
        return bool(gmsh.isInitialized())
    return False


def colliding_cells(mesh, points: np.ndarray) -> list[int]:
    """For each point (shape (n, 3)), a local cell containing it, or -1 when no local cell does."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    tdim = mesh.topology.dim
    if hasattr(dolfinx.geometry, "bb_tree"):
        tree = dolfinx.geometry.bb_tree(mesh, tdim)
        candidates = dolfinx.geometry.compute_collisions_points(tree, points)
    else:
        tree = dolfinx.geometry.BoundingBoxTree(mesh, tdim)
        candidates = dolfinx.geometry.compute_collisions(tree, points)
    colliding = dolfinx.geometry.compute_colliding_cells(mesh, candidates, points)
    num_owned = mesh.topology.index_map(tdim).size_local
    cells = []
    for i in range(points.shape[0]):
        links = [c for c in colliding.links(i) if c < num_owned]
        cells.append(int(links[0]) if links else -1)
    return cells


def write_meshtags_xdmf(xdmf, mesh, tags, name: str) -> None:
    """XDMFFile.write_meshtags under ``name``; 0.9 (a Python method there) also takes the mesh's geometry, 0.5's
    is a pybind11 method without a signature."""
    tags.name = name
    try:
        takes_geometry = "x" in inspect.signature(xdmf.write_meshtags).parameters
    except ValueError:
        takes_geometry = False
    if takes_geometry:
        xdmf.write_meshtags(tags, mesh.geometry)
    else:
        xdmf.write_meshtags(tags)


def write_function_xdmf(xdmf, function, time: float) -> None:
    """XDMFFile.write_function; 0.9 accepts only the mesh's own degree, so higher degrees go through P1."""
    try:
        xdmf.write_function(function, time)
    except RuntimeError:
        mesh = function.function_space.mesh
        shape = function.ufl_shape
        linear = dolfinx.fem.Function(function_space(mesh, "Lagrange", 1, tuple(shape)), name=function.name)
        linear.interpolate(function)
        xdmf.write_function(linear, time)


# --- plotting ------------------------------------------------------------------------------------------------------

def vtk_mesh(space_or_mesh):
    """(topology, cell types, points) of the owned cells for ``pyvista.UnstructuredGrid``, from a Lagrange space
    (points at its dofs) or a mesh (points at its geometry nodes): ``dolfinx.plot.vtk_mesh`` since 0.7,
    ``create_vtk_mesh`` before."""
    import dolfinx.plot

    make = getattr(dolfinx.plot, "vtk_mesh", None) or dolfinx.plot.create_vtk_mesh
    return make(space_or_mesh)
