"""A learning run as a library object and what it writes: :mod:`.session` (a run created or
resumed from its directory, advanced one trial at a time), :mod:`.experiment` (the settings
validated into robots, task, reference and gain), :mod:`.directory` (``run.json``, a summary and
an ``.npz`` of arrays per trial, the learnt CSV), :mod:`.settings` (flags and TOML files),
:mod:`.table` and :mod:`.progress` (what a run prints), :mod:`.external` and
:mod:`.measurements` (a robot outside the process: the files it executes and sends back)."""

from .directory import RunDirectory
from .progress import TrialProgress
from .table import TrialTable

__all__ = ["RunDirectory", "TrialProgress", "TrialTable"]
