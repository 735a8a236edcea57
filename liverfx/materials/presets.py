"""Named parameter sets from the papers, with units, and the registry that builds a law from a name.

Interpretations (the papers leave them open):

- Kobayashi 2009 Table 1 heads its column "G_o" while eq. (8) and the in-vivo text use E_0. liverfx takes the
  values as E0 (the modulus of eq. 8 that the FEM uses). Kobayashi gives no Poisson's ratio; with eq. (5) and
  nu = 0.49, row (a) E0 = 1200 Pa is G = 403 Pa, the linear-regime shear value of his Fig. 3 (400 Pa), so the
  presets use nu = 0.49. Row (c)'s "3,00,000" is 300 000 (Indian digit grouping).
- Gokgol 2012 Table 3 prints no units. Read in Pa, mu0 = 2 (C10 + C01) is about 1.7 kPa, a plausible liver shear
  modulus (in kPa or MPa it would be 1000x too stiff for liver), so liverfx reads them in Pa. The tau values are
  in s (the ramp-and-hold lasts 125 s). No bulk modulus is given (ANSYS's default for the 5-parameter
  Mooney-Rivlin is incompressible); liverfx uses bulk_modulus_Pa = 100 mu0 (nu about 0.495) by default.
"""

from __future__ import annotations

from liverfx.materials.fractional import KobayashiFractional
from liverfx.papers import GOKGOL_TOUGHNESS_J_M2  # noqa: F401  (re-exported: presets name the paper's tables)
from liverfx.materials.hyperelastic import LinearElastic, MooneyRivlin5, NeoHookean
from liverfx.materials.prony import Prony

BULK_TO_SHEAR_RATIO = 100.0

_KOBAYASHI_TABLE_1 = {
    "kobayashi2009.table1a": dict(E0_Pa=1200.0, eps0=0.1, a_eps=21000.0),
    "kobayashi2009.table1b": dict(E0_Pa=2600.0, eps0=0.15, a_eps=45000.0),
    "kobayashi2009.table1c": dict(E0_Pa=5000.0, eps0=0.1, a_eps=300000.0),
}
_GOKGOL_TABLE_3 = {
    "gokgol2012.animal1": (dict(C10_Pa=417.31, C01_Pa=417.09, C20_Pa=419.98, C11_Pa=418.68, C02_Pa=556.29),
                           [0.278, 0.296], [1.162, 8.126]),
    "gokgol2012.animal2": (dict(C10_Pa=456.40, C01_Pa=416.24, C20_Pa=417.82, C11_Pa=418.24, C02_Pa=716.83),
                           [0.351, 0.278], [0.978, 10.573]),
    "gokgol2012.animal3": (dict(C10_Pa=416.28, C01_Pa=447.92, C20_Pa=416.62, C11_Pa=416.81, C02_Pa=735.34),
                           [0.554, 0.123], [4.213, 11.234]),
}


MODELS = {"linear_elastic": LinearElastic, "neo_hookean": NeoHookean, "mooney_rivlin_5": MooneyRivlin5,
          "kobayashi_fractional": KobayashiFractional}

PRESETS = sorted([*_KOBAYASHI_TABLE_1, *_GOKGOL_TABLE_3])

#: Where each preset's numbers are printed (the papers' index: ../shared/papers/README.md).
SOURCES = {
    **{name: f"Kobayashi et al. 2009, Table 1{name[-1]} ({row}); k = 0.1 from the text (the slopes of G' and "
             "G'' in Fig. 2), nu = 0.49 (see the module's notes)"
       for name, row in zip(sorted(_KOBAYASHI_TABLE_1), ("the material tests", "the in vitro model",
                                                         "the in vivo model"))},
    **{name: f"Gokgol et al. 2012, Table 3, animal #{name[-1]} (read in Pa and s); bulk modulus "
             f"{BULK_TO_SHEAR_RATIO:g} x 2 (C10 + C01), liverfx's choice" for name in _GOKGOL_TABLE_3},
}


def preset_parameters(name: str) -> tuple[str, dict, dict | None]:
    """(model, parameters, prony or None) of a preset; parameters carry their units in their names."""
    if name in _KOBAYASHI_TABLE_1:
        return "kobayashi_fractional", dict(_KOBAYASHI_TABLE_1[name], k=0.1, poisson=0.49), None
    if name in _GOKGOL_TABLE_3:
        coefficients, alpha, tau_s = _GOKGOL_TABLE_3[name]
        mu0_Pa = 2.0 * (coefficients["C10_Pa"] + coefficients["C01_Pa"])
        return ("mooney_rivlin_5", dict(coefficients, bulk_modulus_Pa=BULK_TO_SHEAR_RATIO * mu0_Pa),
                {"alpha": alpha, "tau_s": tau_s})
    raise KeyError(f"unknown material preset {name!r}; known presets: {PRESETS}")


def make_material(model: str, parameters: dict, prony: dict | None = None, **options):
    """Build a law from its registry name, parameters with units, and an optional Prony series."""
    try:
        cls = MODELS[model]
    except KeyError:
        raise ValueError(f"unknown material model {model!r}; known models: {sorted(MODELS)}") from None
    law = cls(**options, **parameters)
    if prony:
        unknown = sorted(set(prony) - {"alpha", "tau_s"})
        if unknown:
            raise ValueError(f"material.prony: unknown key(s) {unknown}; expected alpha and tau_s")
        law = Prony(law, prony["alpha"], prony["tau_s"])
    return law


def preset(name: str, *, viscous: bool = True, **options):
    model, parameters, prony = preset_parameters(name)
    return make_material(model, parameters, prony if viscous else None, **options)
