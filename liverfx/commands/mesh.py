"""``liverfx mesh``: a scenario's mesh, written and measured, without solving anything."""

from __future__ import annotations

import sys

NAME = "mesh"
HELP = "build a scenario's mesh, write it (gmsh .msh and XDMF with its named groups) and print its size"
EXAMPLE = "liverfx mesh demos/gokgol_needle_2mm.toml --out results/mesh --quick"


def add_arguments(parser) -> None:
    from liverfx.commands._output import add_scenario_arguments

    add_scenario_arguments(parser, quick_help="the mesh of `liverfx run --quick` (coarser away from the tool path)")


def measure(tagged, degree: int) -> dict:
    """Global figures of a distributed TaggedMesh: cells, vertices, displacement dofs at ``degree`` and the size
    of every named group (owned entities, summed over ranks)."""
    import numpy as np
    from mpi4py import MPI

    from liverfx import _compat

    mesh = tagged.mesh
    comm = mesh.comm
    tdim = mesh.topology.dim
    mesh.topology.create_entities(tdim - 1)
    owned_cells = mesh.topology.index_map(tdim).size_local
    owned_facets = mesh.topology.index_map(tdim - 1).size_local
    space = _compat.vector_space(mesh, degree)
    dofs = space.dofmap.index_map.size_global * space.dofmap.index_map_bs

    def total(indices, owned):
        return int(comm.allreduce(int(np.count_nonzero(np.asarray(indices) < owned)), op=MPI.SUM))

    return {"cells": tagged.info["cells"], "vertices": tagged.info["vertices"],
            "displacement_dofs": int(dofs), "degree": int(degree),
            "cell_groups": {name: total(tagged.cells(name), owned_cells) for name in sorted(tagged.cell_names)},
            "facet_groups": {name: total(tagged.facets(name), owned_facets) for name in sorted(tagged.facet_names)}}


def handle(args) -> int:
    from pathlib import Path

    from mpi4py import MPI

    from liverfx.commands._output import read_scenario, say
    from liverfx.io import write_json
    from liverfx.parallel import on_root
    from liverfx.scenario import ScenarioError

    comm = MPI.COMM_WORLD
    try:
        from liverfx.drivers.run import build_mesh, write_mesh_file

        scenario = read_scenario(args)
        out = Path(comm.bcast(str(args.out if args.out is not None else scenario.output.dir), root=0))
        tagged = build_mesh(scenario, comm)
        figures = measure(tagged, scenario.solver.degree)

        def write_files():  # gmsh runs on one rank, as for the run itself
            out.mkdir(parents=True, exist_ok=True)
            return write_mesh_file(scenario, out / "mesh.msh")

        info = on_root(comm, write_files)
        write_xdmf(tagged, out / "mesh.xdmf")
        write_json(out / "mesh.json", {"scenario": str(args.scenario), "quick": bool(args.quick), **figures,
                                       "builder": _plain(info)}, comm)
    except ScenarioError as error:
        say(f"liverfx mesh: {error}", sys.stderr)
        return 2
    except (OSError, RuntimeError) as error:  # an unwritable --out (a RuntimeError on the ranks that did not write)
        say(f"liverfx mesh: cannot write the mesh files to {args.out or 'the [output] dir'}: {error}", sys.stderr)
        return 2
    groups = ", ".join(f"{name} {count}" for name, count in {**figures["cell_groups"],
                                                               **figures["facet_groups"]}.items())
    say(f"{scenario.title or scenario.name}: {figures['cells']} cells, {figures['vertices']} vertices, "
        f"{figures['displacement_dofs']} displacement dofs (degree {figures['degree']}); groups: {groups} "
        f"-> {out}/mesh.msh, mesh.xdmf, mesh.json")
    return 0


def write_xdmf(tagged, path) -> None:
    """The mesh and its cell and facet tags (named as the groups) in one XDMF file for ParaView."""
    from liverfx import _compat
    from liverfx.io import write_xdmf_atomically

    def write(xdmf):
        xdmf.write_mesh(tagged.mesh)
        _compat.write_meshtags_xdmf(xdmf, tagged.mesh, tagged.cell_tags, "cell_groups")
        _compat.write_meshtags_xdmf(xdmf, tagged.mesh, tagged.facet_tags, "facet_groups")

    write_xdmf_atomically(path, tagged.mesh.comm, write)


def _plain(value):
    """JSON-able data from a builder's figures (dataclasses and tuples inside)."""
    import dataclasses

    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if dataclasses.is_dataclass(value):
        return _plain(dataclasses.asdict(value))
    return value
