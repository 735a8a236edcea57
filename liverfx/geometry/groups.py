"""The names of the mesh groups that the geometry builders make: the builders name their groups with these, and
whoever fixes, loads or measures a group refers to it through them.

Coordinates as in the builders: x across (the radius r in axisymmetry), y from the fixed end to the loaded
surface, where the tool enters and moves in -y.
"""

# -- cells ---------------------------------------------------------------------------------------------------
TISSUE = "tissue"
#: the inclusion of :func:`liverfx.geometry.slab.plane_slab`
VENA_CAVA = "vena_cava"

# -- facets of plane_slab --------------------------------------------------------------------------------------
REAR = "rear"  # y = 0
FRONT = "front"  # y = H, where the tool enters
SIDE = "side"  # the outer vertical side or sides
SYMMETRY = "symmetry"  # x = 0 of the half slab
TOOL_PATH = "tool_path"  # the refined segment of x = 0 in the full slab (interior facets)
VENA_CAVA_WALL = "vena_cava_wall"  # the inclusion's boundary (interior facets)

# -- facets of axisymmetric_block ------------------------------------------------------------------------------
AXIS = "axis"  # x = r0: the symmetry axis, or the channel wall
BASE = "base"  # y = 0
OUTER = "outer"  # x = R (and the outer arc of quarter_annulus)
TOP = "top"  # y = H (and the top of rectangle); with a tool radius an alias of the two below
TOP_INNER = "top_inner"  # y = H, r <= the tool radius
TOP_OUTER = "top_outer"  # y = H, r > the tool radius

# -- facets of the elementary shapes (liverfx.geometry.shapes) ---------------------------------------------------
LEFT, RIGHT, BOTTOM = "left", "right", "bottom"  # rectangle (and TOP)
INNER = "inner"  # quarter_annulus (and OUTER)
SYMMETRY_X, SYMMETRY_Y = "symmetry_x", "symmetry_y"  # quarter_annulus: on x = 0 and on y = 0
