"""The in-trial progress bar: drawn only on terminals, erased when the trial's IK is done."""

from __future__ import annotations

import io

from ilc_pin.runs.progress import TrialProgress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_nothing_is_drawn_when_not_a_terminal():
    stream = io.StringIO()
    bar = TrialProgress(stream)
    for k in range(1, 11):
        bar(k, 10)
    assert stream.getvalue() == "" and not bar.enabled


def test_bar_counts_samples_and_trials_and_erases_itself():
    stream = _Tty()
    bar = TrialProgress(stream, first_trial=3, width=10)
    for _ in range(2):
        for k in range(1, 501):
            bar(k, 500)
    text = stream.getvalue()
    assert "trial 3 [" in text and "trial 4 [" in text and "trial 5" not in text
    assert "250/500 samples" in text and "[#####     ]" in text
    # at most one redraw per percent, and the line is cleared after the last sample of each trial
    assert text.count("\rtrial") <= 2 * 100
    assert text.count("\r\x1b[K") == 2 and text.endswith("\r\x1b[K")
