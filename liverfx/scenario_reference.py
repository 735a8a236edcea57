"""The scenario file's keys: their defaults and meanings, the one home of the reference.

``docs/scenario.md`` is generated from :data:`KEYS` (``python -m liverfx.scenario_reference > docs/scenario.md``),
and ``tests/test_scenario_reference.py`` holds both to the reader (:mod:`liverfx.scenario`): every key it accepts
is documented here and nothing else is, every default given as a value is the one a file without the key gets,
and the generated file is the committed one. A new key without its line here fails the suite.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from liverfx.papers import OKAMURA_KARNOPP_HALF_BAND_MM_S

#: Tables whose keys are not fixed: a law's parameters and options, PETSc's options.
OPEN_TABLES = {"material": "<parameter>", "material.options": "<option>", "solver.snes": "<option>"}


@dataclass(frozen=True)
class Rule:
    """A default that is not one value: how it is found (not checked against the reader as a value)."""

    text: str


#: A key that has no default.
REQUIRED = Rule("required")


@dataclass(frozen=True)
class Key:
    """``names`` of ``table`` ("" for the top level) documented together; ``default`` a value (what a file
    without the key gets) or a :class:`Rule`; ``applies`` says where the key is allowed ("" anywhere, or the
    kinds: ``block``, ``slab``, ``needle``, ``crack``: a needle with a crack)."""

    table: str
    names: tuple[str, ...]
    default: object
    meaning: str
    applies: str = ""


def _k(table, names, default, meaning, applies=""):
    return Key(table, tuple(names.split(", ")), default, meaning, applies)


KEYS: tuple[Key, ...] = (
    _k("", "title, description", "", "free text, used in plot titles and summaries"),
    # -- [geometry]
    _k("geometry", "kind", REQUIRED, "`axisymmetric_block` | `plane_slab`"),
    _k("geometry", "mode", Rule("from kind"), "axisymmetric_block: `axisymmetric` only; plane_slab: `plane_stress` "
       "(the default) or `plane_strain`"),
    _k("geometry", "radius_mm", REQUIRED, "block radius, > 0", "block"),
    _k("geometry", "width_mm, thickness_mm", REQUIRED, "slab width and out-of-plane thickness, > 0", "slab"),
    _k("geometry", "height_mm", REQUIRED, "block or slab height, > 0"),
    _k("geometry", "mesh_size_mm", 2.0, "element size away from the tool, at most half the smallest side"),
    _k("geometry", "refine_size_mm", Rule("mesh_size_mm / 4"), "element size along the tool path (equal segments of "
       "it, the crack path), at most mesh_size_mm; none on the structured and coarse grids"),
    _k("geometry", "refine_depth_mm", Rule("the whole path"), "how far down from the entry point the path is "
       "refined"),
    _k("geometry", "refine_band_mm", Rule("the builder's"), "width of the refined band around the path"),
    _k("geometry", "channel_radius_mm", 0.0, "a pre-cut channel r < r0 along the axis (the crack path is then the "
       "wall r = r0)", "block"),
    _k("geometry", "structured", False, "a regular grid of mesh_size_mm squares cut into two triangles each; both "
       "sides multiples of mesh_size_mm, an even number of columns", "slab"),
    _k("geometry", "coarse", False, "Kobayashi's own mesh, 10 x 10 squares (121 nodes, 200 triangles); mesh_size_mm "
       "is then width / 10", "slab"),
    _k("geometry", "half", False, "the half slab x in [0, width/2] with a symmetry line at x = 0 (the plane crack "
       "model)", "slab"),
    _k("geometry", "side_condition", "free", "the slab's sides x = +-width/2 or the block's outer face x = radius: "
       "`free` | `roller` (held in x, free in y: tissue confined by more tissue around it)"),
    _k("geometry", "inclusion_center_mm, inclusion_semi_axes_mm", None, "[x, y] centre and [a, b] semi-axes of an "
       "elliptic inclusion (the vena cava), both or neither, inside the slab or block. In the block (x = r) it is "
       "centred on the axis (x = 0: a spheroid) or lies in x - a > r0 (a ring), and stays below the refined "
       "needle path"),
    # -- [material]
    _k("material", "model", Rule("required, or the preset's"), "`linear_elastic` | `neo_hookean` | "
       "`mooney_rivlin_5` | `kobayashi_fractional`"),
    _k("material", "preset", None, "a name of `liverfx presets` (liverfx.materials.presets.PRESETS); the other keys "
       "of [material] and [material.prony] override it"),
    _k("material", "<parameter>", Rule("the law's defaults"), "any other key is a parameter of the model: C10_Pa, "
       "bulk_modulus_Pa, E0_Pa, eps0, a_eps, k, poisson, ..."),
    _k("material", "viscous", True, "with a preset: false drops the preset's Prony series"),
    _k("material", "inclusion_stiffness_ratio", 0.001, "with [geometry] inclusion_center_mm: the inclusion's law is "
       "this law with every *_Pa parameter times this factor (Kobayashi: \"approximately 0 Pa\")"),
    _k("material", "prony", Rule("the preset's, or none"), "the table [material.prony]"),
    _k("material", "soft_inclusion", None, "the table [material.soft_inclusion]"),
    _k("material", "options", Rule("{}"), "the table [material.options]"),
    _k("material.prony", "alpha, tau_s", REQUIRED, "relative moduli (each in (0, 1), sum < 1) and time constants "
       "(> 0, s) of the Prony arms around the elastic law"),
    _k("material.soft_inclusion", "y_mm, radius_mm, stiffness_ratio", REQUIRED, "a region of the tissue with its "
       "stiffness scaled, on the fixed mesh: its centre height, its radius and its stiffness / the tissue's (> 0: "
       "< 1 softer, > 1 stiffer). In the block a sphere (x_mm = 0) or a ring; in the slab a cylinder. Not with "
       "[geometry] inclusion_center_mm (liverfx.materials.inclusion)"),
    _k("material.soft_inclusion", "x_mm", 0.0, "its centre's x (0: on the axis, or the slab's centre line)"),
    _k("material.soft_inclusion", "transition_mm", Rule("mesh_size_mm / 2"), "the width of its smooth edge"),
    _k("material.options", "<option>", Rule("the law's"), "keyword options of the law: volumetric = "
       "\"log_barrier\" | \"quadratic\", history = \"fast\" | \"full\", ..."),
    # -- [tool]
    _k("tool", "kind", REQUIRED, "`flat_punch` | `smooth_punch` | `round_probe` | `needle`"),
    _k("tool", "radius_mm, diameter_mm", REQUIRED, "one of the two; smaller than the block radius or half width"),
    _k("tool", "tip_angle_deg", Rule("Gokgol's angle: 12/18/24/30 degrees for the 2/3/4/5 mm needles"), "in (0, "
       "180); required for other diameters", "needle"),
    _k("tool", "tip_radius_mm", 0.0, "in [0, diameter/2): the tip rounded with this radius (0: sharp, as Gokgol's "
       "needles, his Fig. 4); 0 with the cohesive crack in a channel, where the real needle's rounded apex lies "
       "inside the channel", "needle"),
    _k("tool", "friction_coefficient", 0.0, ">= 0; 0 for flat_punch (bonded) and smooth_punch (free)"),
    _k("tool", "shaft_friction", None, "the table [tool.shaft_friction]", "crack"),
    _k("tool.shaft_friction", "preset", None, "\"okamura2004.bovine_liver\" (Okamura 2004 Table I, the means): "
       "Okamura's modified Karnopp friction (eq. 4) per mm of shaft in contact with the opened crack faces, "
       "added to the force on the needle. It replaces Coulomb friction there (friction_coefficient must be 0)",
       "crack"),
    _k("tool.shaft_friction", "C_p_N_mm, D_p_N_mm, b_p_Ns_mm2", Rule("the preset's"), "dynamic and static friction "
       "and damping for positive speeds, >= 0", "crack"),
    _k("tool.shaft_friction", "C_n_N_mm, D_n_N_mm, b_n_Ns_mm2", Rule("the preset's"), "the same for negative "
       "speeds, <= 0", "crack"),
    _k("tool.shaft_friction", "half_band_mm_s", OKAMURA_KARNOPP_HALF_BAND_MM_S, "> 0; speeds below it count as "
       "zero (Okamura's dead band dv/2)", "crack"),
    # -- [fracture]
    _k("fracture", "enabled", True, "false: no crack (indentation by a needle)", "needle"),
    _k("fracture", "toughness_J_m2", Rule("Gokgol 2012 Table 2's average for the diameter"), "> 0; required for a "
       "diameter not in Table 2", "crack"),
    _k("fracture", "model", "node_release", "`node_release`: the path held rigidly and released node by node when "
       "the energy freed pays J x the area (Gokgol's rule, liverfx.fracture) | `cohesive`: the path's face held by a "
       "bilinear cohesive law that the tool wedges open, dissipating J x Gokgol's area (liverfx.cohesive; "
       "converges in the mesh and the contact penalty, docs/theory.md section 5)", "crack"),
    _k("fracture", "increment_mm", 1.0, "> 0; crack advance per release decision (mesh-independent)", "crack"),
    _k("fracture", "release_substeps", 16, ">= 1; substeps over which a released node's reaction relaxes to zero "
       "(the freed energy's quadrature)", "crack"),
    _k("fracture", "release_ratio_step", 0.01, "> 0; before the first rupture a step is split so that the release "
       "ratio (freed energy / J x area) grows by at most this much per substep", "crack"),
    _k("fracture", "channel_energy_fraction", None, "in (0, 1), axisymmetric_block with a crack: the channel radius "
       "r0 is the one whose opening to the needle stores this share of J pi d per mm (for this law and J); then "
       "[geometry] channel_radius_mm must be left out", "crack"),
    _k("fracture", "precut_mm", 0.0, ">= 0; the crack's length at the start: the path is already cut this far in "
       "from the surface (to the first mesh vertex at least that deep; a path cut before, a second insertion), at no "
       "cost; the whole path or more: a needle that follows a cut path and punctures nothing", "crack"),
    _k("fracture", "tip_cuts", False, "the tip cuts the tissue held ahead of it when its push along the path "
       "reaches J x the crack area per mm (the steady cutting force; needs [solver.contact] push_held_tissue); the "
       "energy rule still releases what pays beyond that", "crack"),
    _k("fracture", "critical_opening_mm", 0.25, "> 0, model = cohesive: the face's normal opening (mm) at which it is "
       "cut, its traction fallen to zero; below the needle radius minus the channel radius, so that the needle opens "
       "it. The cohesive strength is 2 G / this: it sets the first rupture's force, J the force after it (a model "
       "parameter to identify from a puncture force, not a measured one)", "crack"),
    _k("fracture", "elastic_opening_fraction", 0.1, "in (0, 1), model = cohesive: the traction peaks at this share "
       "of critical_opening_mm (the initial stiffness: a numerical parameter; 0.05 moves the main demo's forces by "
       "0.1 %)", "crack"),
    _k("fracture", "contact_stiffness_ratio", 10.0, "> 0, model = cohesive: the contact penalty is this x the "
       "cohesive law's initial stiffness ([solver.contact] penalty_scale and penalty_length_mm are not used), so "
       "that the tool's penetration is a fixed share of the elastic opening on every mesh", "crack"),
    _k("fracture", "contact_smoothing_ratio", 2.0, ">= 0, model = cohesive: the contact pressure rises quadratically "
       "over this many times the penetration at which it presses with the cohesive strength (elastic_opening_fraction "
       "x critical_opening_mm / contact_stiffness_ratio), so that a stiffer contact is tighter in its penetration "
       "and its smoothing alike ([solver.contact] penalty_smoothing_mm is refused beside it). Withdrawn, an elastic tissue closes onto the receding "
       "cone with every cut face node just touching it, where the plain penalty's kink (0) stalls Newton's line "
       "search (docs/theory.md, section 4)", "crack"),
    # -- [loading]
    _k("loading", "control", "displacement", "`displacement` (value in mm) | `force` (value in N)"),
    _k("loading", "time_s", REQUIRED, "breakpoints, from 0, strictly increasing"),
    _k("loading", "value", REQUIRED, "values at the breakpoints (piecewise linear), from 0"),
    _k("loading", "steps", 50, "number of evenly spaced load steps (t = 0 excluded)"),
    _k("loading", "max_step_s", None, "> 0: more steps if needed so that no step is longer"),
    _k("loading", "onset_mm", 0.0, ">= 0, displacement control: the programmed displacement at which the tool meets "
       "the tissue (a record that starts in the air); the tissue sees value - onset_mm, nothing before. A fit "
       "parameter (`liverfx fit --params onset_mm ...`)"),
    # -- [output]
    _k("output", "dir", Rule("results/<file stem>"), "output folder (relative to the working directory)"),
    _k("output", "track_points_mm", [], "[[x, y], ...] reference points whose displacement is recorded; each inside "
       "the geometry"),
    # -- [solver]
    _k("solver", "formulation", "displacement", "`displacement` | `mixed` (Taylor-Hood u-p; laws with an "
       "isochoric/volumetric split; its volumetric energy is always k/2 (J - 1)^2, the law's `quadratic` option)"),
    _k("solver", "degree", 2, "displacement degree (>= 2 for mixed)"),
    _k("solver", "quadrature_degree", None, "none: liverfx.problem.default_quadrature_degree"),
    _k("solver", "max_cutbacks", 6, "step halvings allowed: no substep is shorter than the step halved this many "
       "times"),
    _k("solver", "fallback_line_search", "cp", "a substep whose Newton solve fails in its line search is solved "
       "again over the same step with this line search (PETSc's `basic`, `bt`, `l2`, `cp`) before it is cut back; "
       "`none`: cut back at once. `cp` seeks the critical point of the energy along the Newton step, where `bt` "
       "needs the residual's norm to fall, which a contact's kinks can stop (the 3 mm needle pressing the block "
       "27 mm deep: `bt` failed at every cut-back, `cp` passed, `l2` failed a millimetre later)"),
    _k("solver", "snes", Rule("{}"), "the table [solver.snes]"),
    _k("solver", "contact", Rule("the defaults below"), "the table [solver.contact]"),
    _k("solver.snes", "<option>", Rule("liverfx.solve.snes's"), "PETSc options without the leading '-' and the "
       "prefix (snes_rtol = 1e-8, ksp_type = \"preonly\", ...)"),
    _k("solver.contact", "penalty_scale", 100.0, "penalty stiffness = scale x initial shear modulus / the mesh's "
       "smallest cell diameter (or penalty_length_mm)"),
    _k("solver.contact", "penalty_length_mm", None, "> 0: the length the penalty divides the shear modulus by, "
       "in place of the smallest cell diameter, so that the penalty is the same on every mesh (a mesh study of "
       "tip_cuts: the sharp tip's push on the held path is a ring load, which a penalty stiffening with the mesh "
       "concentrates until the solves fail)"),
    _k("solver.contact", "augmentations", 0, "augmented Lagrangian: at most this many Uzawa updates of the contact "
       "multiplier per solve, until the contact conditions hold to the tolerance at every contact node (a solve "
       "still outside it is cut back); the contact is then integrated at the nodes. 0: the pure penalty. Across a "
       "crack's node releases its energy balance does not close yet (issue 15)"),
    _k("solver.contact", "penetration_tolerance_mm", 0.01, "with augmentations: the largest penetration, and the "
       "largest gap still pressed, the augmented Lagrangian accepts; without: only reported against the largest "
       "penetration"),
    _k("solver.contact", "friction_slip_mm", 0.01, "regularisation slip of Coulomb friction"),
    _k("solver.contact", "penalty_smoothing_mm", 0.0, "penetration over which the pressure is C1-smoothed; 0: the "
       "plain penalty; with augmentations at most twice the tolerance; with a cohesive crack [fracture] "
       "contact_smoothing_ratio sets it"),
    _k("solver.contact", "push_held_tissue", False, "tissue still held on the crack path ahead of its front is "
       "pushed by the tip along the path, as exact contact would, not through the tool's distance (which pushes it "
       "sideways into its constraint, so that only the penalty keeps the tip from passing); needs [fracture] "
       "enabled. The rupture still depends on the penalty then (README, issue 15)"),
)

_DEFAULTS = {(key.table, name): key.default for key in KEYS for name in key.names
             if not isinstance(key.default, Rule)}


def default(table: str, name: str):
    """The value a scenario file without ``name`` in ``table`` ("" for the top level) gets: the reader and the
    specs take their defaults from here, the one home of each. KeyError for a key whose default is a rule."""
    try:
        value = _DEFAULTS[(table, name)]
    except KeyError:
        raise KeyError(f"[{table}] {name} has no default value in liverfx.scenario_reference.KEYS") from None
    return list(value) if isinstance(value, list) else value


_APPLIES = {"block": "axisymmetric_block only", "slab": "plane_slab only", "needle": "needle only",
            "crack": "needle with a crack only"}


def _shown(value) -> str:
    if isinstance(value, Rule):
        return value.text
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def markdown() -> str:
    """The reference as Markdown: a table per TOML table, in the order of :data:`KEYS`."""
    lines = ["# Scenario files: keys, defaults and meanings", "",
             "Generated from `liverfx/scenario_reference.py` (`python -m liverfx.scenario_reference > "
             "docs/scenario.md`); the tests hold it to the reader, so it cannot go stale. A scenario is one TOML "
             "file; a misspelt or unknown key is an error naming the file, the key and the value. Units: mm, N, s; "
             "material parameters in Pa. Coordinates are in the `liverfx/scenario.py` docstring.", ""]
    table = None
    for key in KEYS:
        if key.table != table:
            table = key.table
            lines += ["", f"## [{table}]" if table else "## top level", "", "| key | default | meaning |",
                      "|---|---|---|"]
        where = f"{_APPLIES[key.applies]}: " if key.applies else ""
        names = ", ".join(f"`{name}`" for name in key.names)
        cells = (names, _shown(key.default), where + key.meaning)
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(lines).replace("\n\n\n", "\n\n") + "\n"


if __name__ == "__main__":
    sys.stdout.write(markdown())
