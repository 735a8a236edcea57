"""Write the demos' meshes as gmsh .msh files: ``python meshes/build.py OUTDIR [NAME ...]``.

liverfx builds its meshes at run time from the builder functions (gmsh on rank 0, nothing read from disk); this
script runs the same builders with the parameters below and saves each model, so a mesh can be looked at in gmsh
or ParaView, or used by another code. ``OUTDIR/meshes.json`` lists each file with its builder, parameters and
figures (nodes, load point, refined crack path). Without names every mesh below is written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from liverfx.geometry.axisymmetric import axisymmetric_block_model  # noqa: E402
from liverfx.geometry.gmsh_model import write_msh  # noqa: E402
from liverfx.geometry.slab import KOBAYASHI_IN_VIVO_VENA_CAVA, plane_slab_model  # noqa: E402

#: name -> (builder, parameters). Sizes in mm; the geometry sections of the scenario files in demos/ (a refined
#: path without refine_depth_mm covers the whole line x = 0).
MESHES = {
    # Kobayashi in vitro creep: the paper's 121-node, 200-triangle slab, load node at the front centre ...
    "kobayashi_in_vitro_coarse": (plane_slab_model, {"coarse": True}),
    # ... and the demo's refined slab (demos/kobayashi_in_vitro_creep.toml)
    "kobayashi_in_vitro": (plane_slab_model, {"mesh_size_mm": 3.0, "refine_size_mm": 0.5}),
    # Kobayashi in vivo, 70 x 70 mm, with the vena cava (demos/kobayashi_in_vivo*.toml); the coarse one marks the
    # vessel's triangles in the paper's grid
    "kobayashi_in_vivo": (plane_slab_model, {"width_mm": 70.0, "height_mm": 70.0, "mesh_size_mm": 3.5,
                                             "refine_size_mm": 0.5}),
    "kobayashi_in_vivo_vena_cava": (plane_slab_model, {"width_mm": 70.0, "height_mm": 70.0, "mesh_size_mm": 3.5,
                                                       "refine_size_mm": 0.5,
                                                       "inclusion": KOBAYASHI_IN_VIVO_VENA_CAVA}),
    "kobayashi_in_vivo_coarse": (plane_slab_model, {"width_mm": 70.0, "height_mm": 70.0, "coarse": True,
                                                    "inclusion": KOBAYASHI_IN_VIVO_VENA_CAVA}),
    # plane needle insertion: half slab, crack along x = 0, one vertex every 0.25 mm over the first 25 mm
    "needle_half_slab": (plane_slab_model, {"mesh_size_mm": 3.0, "refine_size_mm": 0.25, "refine_depth_mm": 25.0,
                                            "half": True}),
    # Gokgol: probe indentation and ramp-and-hold (demos/gokgol_indentation.toml, gokgol_ramp_hold.toml)
    "gokgol_probe_block": (axisymmetric_block_model, {"radius_mm": 40.0, "height_mm": 50.0, "mesh_size_mm": 4.0,
                                                      "refine_size_mm": 0.5}),
    # Gokgol: 2 mm needle insertion (demos/gokgol_needle_2mm.toml), crack along a 0.1 mm pre-cut channel
    "gokgol_needle_block": (axisymmetric_block_model, {"radius_mm": 40.0, "height_mm": 50.0, "mesh_size_mm": 4.0,
                                                       "refine_size_mm": 0.25, "channel_radius_mm": 0.1}),
    # flat punch (radius 10 mm) on a Mooney-Rivlin cylinder R 30, H 40 (demos/mooney_rivlin_flat_punch.toml)
    "punch_cylinder": (axisymmetric_block_model, {"radius_mm": 30.0, "height_mm": 40.0, "mesh_size_mm": 2.0,
                                                  "refine_size_mm": 0.5, "tool_radius_mm": 10.0}),
}


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "__dataclass_fields__"):
        return {k: _plain(getattr(value, k)) for k in value.__dataclass_fields__}
    return value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", type=Path)
    parser.add_argument("names", nargs="*", help=f"meshes to write (default all): {', '.join(MESHES)}")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.names) - set(MESHES))
    if unknown:
        parser.error(f"unknown mesh name(s) {unknown}; known: {sorted(MESHES)}")
    args.outdir.mkdir(parents=True, exist_ok=True)
    index = {}
    for name in args.names or MESHES:
        builder, params = MESHES[name]
        model_name, build = builder(**params)
        path = args.outdir / f"{name}.msh"
        info = write_msh(model_name, build, path)
        index[name] = {"file": path.name, "builder": builder.__name__.removesuffix("_model"),
                       "parameters": _plain(params), "info": _plain(info)}
        print(f"{path}: {info.get('gmsh_nodes', '?')} nodes")
    (args.outdir / "meshes.json").write_text(json.dumps(index, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
