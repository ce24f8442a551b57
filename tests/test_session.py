"""A run as a library object (``RunSession``): validated before anything is written, advanced a
trial at a time by any plant, saved as it goes, resumed from its directory."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from conftest import URDF

from ilc_pin.errors import ConfigurationError, IlcPinError, OutputError
from ilc_pin.ik import IKSolver
from ilc_pin.ilc import run_ilc
from ilc_pin.plant import KinematicPlant
from ilc_pin.runs.directory import RUN_FILE, RunDirectory
from ilc_pin.runs.session import RunSession
from ilc_pin.runs.settings import merge, normalise

ARM6 = str(URDF / "arm6_nominal.urdf")
ARM6_WORN = str(URDF / "arm6_worn.urdf")


def _settings(**values):
    return merge({key: normalise(key, value) for key, value in values.items()})


def _tree(path):
    return {
        str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in path.rglob("*")
        if p.is_file()
    }


def test_open_validates_and_writes_nothing(tmp_path):
    out = tmp_path / "run"
    session = RunSession.open(_settings(out=str(out), max_trials=3), tmp_path / "work")
    assert not out.exists() and session.directory is None and not session.resumed
    assert session.out == out.absolute() and session.trials == []
    with pytest.raises(IlcPinError, match="learning gain"):
        RunSession.open(_settings(out=str(out), gamma="-1"), tmp_path)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="not a directory"):
        RunSession.open(_settings(out=str(tmp_path / "file")), tmp_path)
    assert not out.exists()


def test_a_session_stepped_by_hand_is_the_learning_loop_saved_trial_by_trial(tmp_path):
    out = tmp_path / "run"
    session = RunSession.open(_settings(out=str(out), max_trials=4, tol=1e-12), tmp_path)
    exp = session.experiment
    session.start()
    assert json.loads((out / RUN_FILE).read_text())["status"] == "running"
    seen = []
    session.observers.append(
        lambda record: seen.append((record.index, len(list((out / "trials").glob("trial_*.json")))))
    )
    plant = KinematicPlant(exp.actual, exp.task)
    while session.stop is None:
        theta = session.plan()
        assert ((theta >= exp.nominal.lower) & (theta <= exp.nominal.upper)).all()
        session.record(plant.execute(theta))
    result = session.finish()
    assert seen == [(1, 1), (2, 2), (3, 3), (4, 4)]  # each trial on disk before the observers see it
    whole = run_ilc(
        IKSolver(exp.nominal, exp.task, theta_rest=exp.start), plant, exp.reference, exp.gain,
        tol=1e-12, max_trials=4, metric=exp.metric, theta0=exp.start,
    )  # fmt: skip
    assert (result.status, result.reason) == (whole.status, whole.reason) == ("trial_cap", whole.reason)
    stored = RunDirectory.open(out).trials()
    for a, b in zip(stored, whole.trials, strict=True):
        np.testing.assert_array_equal(a.theta, b.theta)
        np.testing.assert_array_equal(a.y, b.y)
    assert json.loads((out / RUN_FILE).read_text())["status"] == "trial_cap"


def test_any_plant_measures_the_trials(tmp_path):
    """A plant that is not a robot model: the worn arm measured with a fixed 1 mm bias in x."""
    session = RunSession.open(_settings(out=str(tmp_path / "run"), max_trials=3, tol=1e-9), tmp_path)
    exp = session.experiment
    worn = KinematicPlant(exp.actual, exp.task)

    class Biased:
        def execute(self, theta):
            return worn.execute(theta) + np.array([1e-3, 0.0])

    result = session.run(Biased())
    assert len(result.trials) == 3
    np.testing.assert_allclose(result.trials[0].y, worn.execute(result.trials[0].theta) + [1e-3, 0.0])
    # the learning compensates the bias too: the biased measurement approaches the reference
    assert result.trials[-1].norms["max"] < 0.1 * result.trials[0].norms["max"]


def test_resume_continues_the_stored_trials_and_refuses_other_settings(tmp_path):
    out = tmp_path / "run"
    first = RunSession.open(
        _settings(nominal=ARM6, actual=ARM6_WORN, out=str(out), max_trials=2, tol=1e-12), tmp_path
    )
    first.run()
    before = _tree(out)
    with pytest.raises(ConfigurationError, match="settings differ.*reference_sha256"):
        RunSession.open(_settings(radius=0.06), tmp_path, resume=out)
    with pytest.raises(ConfigurationError, match="drop --out"):
        RunSession.open(_settings(out=str(tmp_path / "other")), tmp_path, resume=out)
    again = RunSession.open(_settings(max_trials=3), tmp_path, resume=out)
    assert _tree(out) == before  # opening for a resume writes nothing
    assert again.resumed and [t.index for t in again.trials] == [1, 2] and again.stop is None
    result = again.run()
    assert [t.index for t in result.trials] == [1, 2, 3]
    uninterrupted = RunSession.open(
        _settings(nominal=ARM6, actual=ARM6_WORN, out=str(tmp_path / "u"), max_trials=3, tol=1e-12), tmp_path
    )
    whole = uninterrupted.run()
    np.testing.assert_allclose(result.trials[-1].theta, whole.trials[-1].theta, atol=1e-12)
    assert (
        RunDirectory.open(out).manifest["status"] == "trial_cap"
        and len(RunDirectory.open(out).manifest["resumed"]) == 1
    )


def test_an_interrupted_session_is_marked_and_resumable(tmp_path):
    out = tmp_path / "run"
    session = RunSession.open(_settings(out=str(out), max_trials=5), tmp_path)
    session.step()
    assert session.interrupted() == 1
    assert RunDirectory.open(out).manifest["status"] == "interrupted"
    resumed = RunSession.open(_settings(), tmp_path, resume=out)
    assert [t.index for t in resumed.trials] == [1] and resumed.stop is None


def test_record_needs_a_planned_trial(tmp_path):
    session = RunSession.open(_settings(out=str(tmp_path / "run")), tmp_path)  # plans trial 1 (reach)
    session.step()
    with pytest.raises(RuntimeError, match="plan"):
        session.record(session.experiment.reference)
