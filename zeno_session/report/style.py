"""The report's look, shared by the PDF and the workbook charts: one colour per role.

Robot and subject keep the same colour on every page and in every chart (Okabe–Ito
colour-blind-safe hues), so a reader learns them once.
"""

from __future__ import annotations

#: the robot's commanded trajectory
ROBOT = "#0072B2"
#: the robot's measured (present) positions, a lighter shade of the robot's colour
ROBOT_PRESENT = "#56B4E9"
#: the subject's imitation
SUBJECT = "#D55E00"
#: one colour per gesture × hand × load group in the score charts (never robot/subject hues)
GROUPS: tuple[str, ...] = ("#009E73", "#CC79A7", "#7F7F7F", "#E69F00", "#000000", "#F0E442")

#: what a DTW value measures, by the scorer's normalisation (SPEC §5)
DTW_UNITS: dict[str, str] = {"robot": "robot-normalised units", "zscore": "z-score units",
                             "none": "°"}


def dtw_unit(normalize: str | None) -> str:
    """The unit of a DTW distance scored with `normalize` ("robot" when unknown)."""
    return DTW_UNITS.get(str(normalize or "robot"), "robot-normalised units")


def hex_rgb(colour: str) -> str:
    """"#0072B2" -> "0072B2" (the form Excel's chart XML takes)."""
    return colour.lstrip("#").upper()
