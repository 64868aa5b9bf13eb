"""Ratios quoted by the thesis (section 2.1) — calibration *targets*, never results.

They are data to fit the planetary ratios to (:mod:`gearbox_models.fit`); the model's own
ratios are always derived from the bond graph.  As the thesis' table lost its columns in
extraction, the values are those restated in the project's digest.  They are not all
consistent with the kinematics: with i3 = 1.71 and i7 = 0.72 the kinematics force
i6 = 0.861 and :math:`|i_R|` = 4.40.
"""

QUOTED_RATIOS: dict[str, float] = {
    "1": 4.67,
    "2": 2.54,
    "3": 1.71,
    "4": 1.18,
    "5": 1.00,
    "6": 0.80,
    "7": 0.72,
    "R": -3.78,  # quoted as a magnitude; reverse turns the output backwards
}
