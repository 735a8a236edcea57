"""``soft_inclusion``: a compliant region of the tissue (a vessel), its position and size fitted on the fixed mesh.

The region is ``[material.soft_inclusion]`` (:mod:`liverfx.materials.inclusion`): a disc on the tool's axis
(a sphere in the axisymmetric block, a ring hugging a needle's channel, a cylinder in the plane slab) whose
stiffness is a vessel's, :data:`~liverfx.scenario.VESSEL_STIFFNESS_RATIO` of the tissue's (Kobayashi 2009's vena
cava), with its depth ``y_mm`` and ``radius_mm`` fitted. Its centre, size and stiffness are ``fem.Constant``s,
so a fit builds no mesh.

What a record can tell. One force record of a punch cannot show an inclusion at all: under a prescribed
indentation the deformed shape hardly depends on where the tissue is soft, so the region only lowers the force
by a factor that the tissue's modulus absorbs. Measured on the discrepancy demo's coarse punch (ramp to 5 mm,
1 % noise): regions that change the record by 6 to 21 times the noise leave 0.01 times the noise once C10 is
refitted. Two records of the same tissue under tools of different widths do show it: the narrow tool's
deformation stays above the region, the wide one's reaches it, so the two records want different moduli. Hence
the signature needs at least two records (:func:`~liverfx.analysis.discrepancy.diagnose` with a list), and is
the spread of the records' moduli: each record's residual regressed on its own fitted response, beside one
modulus for all and each record's tare. The stiffness is held, not fitted: with it free, the ratio and the radius
are one combination for such records (measured correlation +1.000), while position and size with a vessel's
stiffness are determined (1.8 % and 1.9 % standard errors on two punches, 3 and 10 mm).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from liverfx.analysis.effects.base import Context, Effect, Signature, deepest_parts_of_ramps, regression_gain

#: Where the fit starts: the region's centre this many times the widest tool's radius below the surface (at most
#: this fraction of the lowest block's height), and its radius half that depth.
START_DEPTH_RADII = 1.0
MAX_START_DEPTH_FRACTION = 0.5
START_RADIUS_FRACTION = 0.5
_PATH = "material.soft_inclusion"


class SoftInclusion(Effect):
    name = "soft_inclusion"
    description = ("a compliant region (a vessel) below the tool: records under tools of different widths want "
                   "different moduli")

    def cannot_extend(self, scenario) -> str | None:
        if scenario.material.soft_inclusion is not None:
            return "the model already has a soft inclusion"
        if scenario.geometry.has_inclusion:
            return "the model already has a meshed inclusion ([geometry] inclusion_center_mm)"
        return None

    def signature(self, context: Context) -> Signature:
        """One record alone cannot show it (its modulus absorbs the region): see :meth:`joint_signature`."""
        return Signature(0.0, 0)

    def joint_signature(self, contexts: Sequence[Context]) -> Signature:
        """The residuals of all records, in noise units, regressed on each record's own fitted response beside
        one response scale for all and each record's tare: the gain of letting the records' moduli differ,
        with one degree of freedom per record beyond the first."""
        if len(contexts) < 2:
            return Signature(0.0, 0)
        sizes = [c.time_s.size for c in contexts]
        offsets = np.cumsum([0] + sizes)
        rows = offsets[-1]
        residual = np.concatenate([c.residual / c.noise for c in contexts])
        tares, own = np.zeros((rows, len(contexts))), np.zeros((rows, len(contexts)))
        for i, (c, a, b) in enumerate(zip(contexts, offsets[:-1], offsets[1:])):
            tares[a:b, i] = 1.0 / c.noise
            own[a:b, i] = c.fitted / c.noise
        common = own.sum(axis=1, keepdims=True)
        gain, _ = regression_gain(residual, np.column_stack([tares, common]), own[:, 1:])
        widest = max(c.scenario.tool.radius_mm for c in contexts)
        surface = min(c.scenario.geometry.height_mm for c in contexts)
        depth = min(START_DEPTH_RADII * widest, MAX_START_DEPTH_FRACTION * surface)
        where = tuple(p for c in contexts for p in c.phases)
        return Signature(gain, len(contexts) - 1, where,
                         {"y_mm": surface - depth, "radius_mm": START_RADIUS_FRACTION * depth})

    def extend(self, scenario, hints: dict):
        from liverfx.scenario import VESSEL_STIFFNESS_RATIO

        depth = START_DEPTH_RADII * scenario.tool.radius_mm
        y = float(hints.get("y_mm", scenario.geometry.height_mm - depth))
        radius = float(hints.get("radius_mm", START_RADIUS_FRACTION * depth))
        axis = max(0.0, scenario.geometry.x_range_mm[0])  # a needle's channel wall, in a block with a channel
        region = {"x_mm": axis, "y_mm": y, "radius_mm": radius, "stiffness_ratio": VESSEL_STIFFNESS_RATIO}
        return (scenario.with_changes({_PATH: region}),
                {f"{_PATH}.y_mm": y, f"{_PATH}.radius_mm": radius})

    def held_out(self, phases, step_times_s):
        return deepest_parts_of_ramps(phases)
