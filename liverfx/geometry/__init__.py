"""gmsh-built geometries: each builder runs gmsh on rank 0 and returns a :class:`TaggedMesh` with named tags
(the names: :mod:`liverfx.geometry.groups`)."""

from liverfx.geometry.axisymmetric import axisymmetric_block
from liverfx.geometry.gmsh_model import TaggedMesh, build_with_gmsh, write_msh
from liverfx.geometry.shapes import quarter_annulus, rectangle
from liverfx.geometry.slab import (KOBAYASHI_IN_VITRO, KOBAYASHI_IN_VIVO, KOBAYASHI_IN_VIVO_VENA_CAVA, Inclusion,
                                   kobayashi_in_vivo_slab, plane_slab)
from liverfx.geometry.tools import (NUMPY_OPS, TOOL_KINDS, UFL_OPS, FlatPunch, Needle, RoundProbe, SmoothPunch,
                                    make_tool)

__all__ = ["TaggedMesh", "build_with_gmsh", "write_msh", "quarter_annulus", "rectangle", "plane_slab",
           "kobayashi_in_vivo_slab", "Inclusion", "KOBAYASHI_IN_VITRO", "KOBAYASHI_IN_VIVO",
           "KOBAYASHI_IN_VIVO_VENA_CAVA", "axisymmetric_block", "make_tool", "TOOL_KINDS", "FlatPunch", "SmoothPunch",
           "RoundProbe", "Needle", "NUMPY_OPS", "UFL_OPS"]
