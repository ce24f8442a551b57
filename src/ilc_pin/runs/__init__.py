"""A learning run as a library object and what it writes: :mod:`.session` (a run created or
resumed from its directory, advanced one trial at a time), :mod:`.experiment` (the settings
validated into robots, task, reference and gain), :mod:`.directory` (``run.json``, one file per
trial, the learnt CSV), :mod:`.settings` (flags and TOML files), :mod:`.table` and
:mod:`.progress` (what a run prints)."""

from .directory import RunDirectory
from .progress import TrialProgress
from .table import TrialTable

__all__ = ["RunDirectory", "TrialProgress", "TrialTable"]
