"""Studies: many learning runs over worn twins of one robot and a grid of settings, on Dask.

:mod:`~ilc_pin.studies.design` (the twins and the grid, pure), :mod:`~ilc_pin.studies.runner`
(one run and a batch of them, on any worker), :mod:`~ilc_pin.studies.engine` (Dask),
:mod:`~ilc_pin.studies.store` (the study directory), :mod:`~ilc_pin.studies.summary` (what it
found). ``ilc-pin study`` (:mod:`ilc_pin.cli.study`) puts them together.
"""

from .design import LAWS, Row, StudyDesign, twin_changes
from .runner import COLUMNS, StudyContext, make_spec, run_batch, run_row

__all__ = [
    "COLUMNS",
    "LAWS",
    "Row",
    "StudyContext",
    "StudyDesign",
    "make_spec",
    "run_batch",
    "run_row",
    "twin_changes",
]
