"""SPEC §9 study analysis: the thesis' validation study (chapter 5), rerun on any data.

`run_study(paths)` reads session folders and/or long tables (`inputs`), sorts them into
subjects × loads tables per gesture × hand × joint, cleans each column with the IQR rule and
Welch-tests every load against 0 lb (`analysis`, with the equations in `stats`); `report`
writes the workbook, CSV and plots. Pure Python + scipy's t distribution; openpyxl and
matplotlib are imported only by the writers.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence

from zeno_session.errors import InputError
from zeno_session.study.analysis import (
    JointTable,
    Refusal,
    Removed,
    Selection,
    StudyResult,
    TestRow,
    analyse,
)
from zeno_session.study.inputs import (
    JOINTS,
    Inputs,
    Mapper,
    Observation,
    Problem,
    read_inputs,
)
from zeno_session.study.report import summary_text, write_csv, write_plots, write_xlsx
from zeno_session.study.stats import (
    Fences,
    TooFewValues,
    WelchResult,
    holm,
    iqr_fences,
    quartiles_exc,
    welch_greater,
)

__all__ = [
    "JOINTS", "Fences", "Inputs", "JointTable", "Observation", "Problem", "Refusal", "Removed",
    "Selection", "StudyResult", "TestRow", "TooFewValues", "WelchResult", "analyse", "holm",
    "iqr_fences", "quartiles_exc", "read_inputs", "run_study", "summary_text", "welch_greater",
    "write_csv", "write_plots", "write_xlsx",
]


def run_study(paths: Iterable[str | os.PathLike[str]], *, alpha: float = 0.05,
              select_by_variance: bool = False, keep_joints: int = 2,
              loads: Sequence[float] | None = None,
              critical_t: float | None = None, mapper: Mapper | None = None) -> StudyResult:
    """Read `paths` and run the whole study; InputError when nothing in them is usable.

    `select_by_variance` rebuilds each weighted score (eq. 10) from the `keep_joints` arm
    joints with the largest variance of the robot's joint angles, read from the session
    folders (see `analysis.select_by_variance`; a table input is refused); `loads`
    restricts the accepted loads (others are skipped as unknown); `critical_t` decides by
    t > critical_t (the thesis' 1.645) instead of p < alpha; `mapper` reads the session
    folders in parallel (`read_inputs`; `study --workers` passes the Dask engine's).
    """
    paths = list(paths)
    if not paths:
        raise InputError("study", "no input given")
    inputs = read_inputs(paths, loads=loads, robot=select_by_variance, mapper=mapper)
    if not inputs.observations:
        if not inputs.problems:
            raise InputError(paths[0] if len(paths) == 1 else "study",
                             "no data rows (no usable DTW value in the input)")
        first = inputs.problems[0]
        where = first.text()[len(first.source) + 2:]
        more = (f"; {len(inputs.problems) - 1} more problem(s)" if len(inputs.problems) > 1
                else "")
        raise InputError(first.source, f"{where} (no usable DTW value in the input{more})")
    return analyse(inputs, alpha, select_variance=select_by_variance, keep_joints=keep_joints,
                   critical_t=critical_t)
