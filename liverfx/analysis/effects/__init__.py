"""The catalogue of model extensions the discrepancy workflow (:mod:`liverfx.analysis.discrepancy`) can name.

Each effect is one module holding one :class:`~liverfx.analysis.effects.base.Effect`: its name, the base models
it extends, the parameters it adds with their starting values, the signature it leaves in a residual, the
held-out data that must confirm it, and how it changes a scenario (``Scenario.with_changes``). A new effect is a
new module here and one line in :data:`CATALOGUE`.
"""

from liverfx.analysis.effects.base import Context, Effect, Signature
from liverfx.analysis.effects.fractional import FractionalCreep
from liverfx.analysis.effects.friction import ShaftFriction
from liverfx.analysis.effects.inclusion import SoftInclusion
from liverfx.analysis.effects.puncture import Puncture
from liverfx.analysis.effects.relaxation import ViscoelasticRelaxation
from liverfx.analysis.effects.stiffening import StrainStiffening

#: The effects the workflow tries, by name.
CATALOGUE: dict[str, Effect] = {effect.name: effect for effect in (ViscoelasticRelaxation(), FractionalCreep(),
                                                                  StrainStiffening(), ShaftFriction(),
                                                                  Puncture(), SoftInclusion())}

__all__ = ["CATALOGUE", "Context", "Effect", "Signature"]
