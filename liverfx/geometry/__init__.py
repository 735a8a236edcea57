"""gmsh-built geometries: each builder runs gmsh on rank 0 and returns a :class:`TaggedMesh` with named tags."""

from liverfx.geometry.gmsh_model import TaggedMesh, build_with_gmsh
from liverfx.geometry.shapes import quarter_annulus, rectangle

__all__ = ["TaggedMesh", "build_with_gmsh", "quarter_annulus", "rectangle"]
