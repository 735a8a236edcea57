"""Numbers printed in the three source papers (../shared/papers), each in one place; plain data, no imports.

The material parameter tables (Kobayashi Table 1, Gokgol Table 3) live with their interpretation in
:mod:`liverfx.materials.presets`.
"""

#: Gokgol 2012 section 2: needle diameter (mm) -> entry (tip) angle (degrees).
GOKGOL_TIP_ANGLE_DEG = {2.0: 12.0, 3.0: 18.0, 4.0: 24.0, 5.0: 30.0}

#: Gokgol 2012 Table 2: needle diameter (mm) -> average fracture toughness (J/m^2).
GOKGOL_TOUGHNESS_J_M2 = {2.0: 110.83, 3.0: 70.63, 4.0: 45.88, 5.0: 22.33}

#: Gokgol 2012 Table 1: needle diameter (mm) -> the crack area dA (mm^2) of animals #1, #2 and #3, each the mean of
#: 4 tests (Table 1's W_f is J x dA in microjoules, whatever its header says: 120.3 J/m^2 x 8.07 mm^2 = 970.8 uJ).
GOKGOL_TABLE1_CRACK_AREA_MM2 = {2.0: (8.07, 10.28, 11.42), 3.0: (24.88, 19.42, 25.94), 4.0: (78.74, 54.39, 57.37),
                                5.0: (36.35, 33.21, 38.94)}

#: Gokgol 2012 Table 4, "Average" row: needle diameter (mm) -> fracture toughness (J/m^2) of the silicone sample,
#: averaged over the insertion rates 0.5, 3 and 5 mm/s (4 insertions each).
GOKGOL_TABLE4_TOUGHNESS_J_M2 = {2.0: 143.44, 3.0: 90.00, 4.0: 52.90, 5.0: 32.16}

#: Kobayashi 2009's in vitro mesh: 10 x 10 squares, two triangles each (121 nodes, 200 triangles).
KOBAYASHI_COARSE_DIVISIONS = 10

#: Okamura 2004 Table I, bovine liver: modified Karnopp friction per unit needle length (eq. 4), as printed
#: (N/m and N s/m^2): parameter -> (mean, standard deviation).
OKAMURA_KARNOPP_TABLE1 = {"D_p": (18.45, 5.42), "D_n": (-18.23, 4.30), "b_p": (212.31, 45.70),
                          "b_n": (-293.08, 30.73), "C_p": (10.57, 4.34), "C_n": (-11.96, 4.40)}
#: Okamura 2004 section III-C: velocities below this (mm/s) count as zero (Delta v / 2).
OKAMURA_KARNOPP_HALF_BAND_MM_S = 0.005
#: The Table I means in liverfx's units, as the keys of [tool.shaft_friction] name them (N/mm: N/m / 1000;
#: N s/mm^2: N s/m^2 / 10^6).
OKAMURA_KARNOPP_BOVINE_LIVER = {
    **{f"{name}_N_mm": OKAMURA_KARNOPP_TABLE1[name][0] / 1e3 for name in ("C_p", "C_n", "D_p", "D_n")},
    **{f"{name}_Ns_mm2": OKAMURA_KARNOPP_TABLE1[name][0] / 1e6 for name in ("b_p", "b_n")},
    "half_band_mm_s": OKAMURA_KARNOPP_HALF_BAND_MM_S}


def by_diameter(table: dict, diameter_mm: float):
    """The entry of a per-needle ``table`` for a needle of ``diameter_mm`` (to 1e-9 mm), or None for a diameter
    the paper did not test."""
    for key, value in table.items():
        if abs(key - diameter_mm) <= 1e-9:
            return value
    return None
