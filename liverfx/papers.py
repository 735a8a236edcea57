"""Numbers printed in the three source papers (../shared/papers), each in one place; plain data, no imports.

The material parameter tables (Kobayashi Table 1, Gokgol Table 3) live with their interpretation in
:mod:`liverfx.materials.presets`.
"""

#: Gokgol 2012 section 2: needle diameter (mm) -> entry (tip) angle (degrees).
GOKGOL_TIP_ANGLE_DEG = {2.0: 12.0, 3.0: 18.0, 4.0: 24.0, 5.0: 30.0}

#: Gokgol 2012 Table 2: needle diameter (mm) -> average fracture toughness (J/m^2).
GOKGOL_TOUGHNESS_J_M2 = {2.0: 110.83, 3.0: 70.63, 4.0: 45.88, 5.0: 22.33}

#: Kobayashi 2009's in vitro mesh: 10 x 10 squares, two triangles each (121 nodes, 200 triangles).
KOBAYASHI_COARSE_DIVISIONS = 10
