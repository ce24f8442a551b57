"""Every URDF of the installed example-robot-data, run as a new user would (issue 28): ``ilc-pin
info FILE --json``, then ``ilc-pin run --nominal FILE --ee TOOL --wear "--scale J=1.02 --offset
K=0,0.003,0" --task position``, short (:data:`SAMPLES` samples, :data:`TRIALS` trials), in this
process. TOOL is the end of the longest chain ``info`` lists (the last of the longest), J the middle
one of its chain's joints whose origin has a length (a link to lengthen), K the chain's last
movable joint. A refusal's ``use --task ...`` is followed too (:func:`hinted`). The files are
the installed distribution's, found at test time; nothing here is a copied list. Not a test
module: tests/test_zoo.py and tests/test_readme.py import it, and share one pass per process.

Also an independent oracle: :func:`tool_position` puts learnt joints into Pinocchio's own model of
a URDF (its default parser: mimic joints as plain joints, their values set here from the file's
``<mimic>`` elements; continuous joints as cos/sin) and reads the tool's position.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import re
import shutil
import tempfile
import time
import traceback
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from ilc_pin.cli import main
from ilc_pin.robots import example_robot_dir

SAMPLES = 12
TRIALS = 8
ROBOTS = example_robot_dir()
MOVABLE_TYPES = ("revolute", "continuous", "prismatic", "floating", "planar")


def urdf_files() -> list[str]:
    """Every ``.urdf`` under the installed robots folder, relative to it, sorted."""
    return sorted(str(p.relative_to(ROBOTS)) for p in ROBOTS.rglob("*.urdf"))


def has_movable_joint(rel: str) -> bool:
    """The file has a ``<joint>`` of a type that moves (read from its XML, not by ilc_pin)."""
    root = ET.parse(ROBOTS / rel).getroot()
    return any(j.get("type") in MOVABLE_TYPES for j in root.findall("joint"))


@dataclass
class Run:
    """One ``ilc-pin run`` of a file: its flags, exit code, output and run directory."""

    flags: list[str]
    code: int
    out: str
    err: str
    directory: Path

    @property
    def manifest(self) -> dict | None:
        path = self.directory / "run.json"
        return json.loads(path.read_text()) if path.exists() else None

    @property
    def converged(self) -> bool:
        return self.code == 0 and (self.manifest or {}).get("status") == "converged"


@dataclass
class Outcome:
    """What ``info`` and ``run`` did with one file."""

    urdf: str
    info_code: int
    info_err: str
    info: dict | None
    tool: str | None = None
    joints: tuple[str, str] | None = None  # (J, K)
    chain: list[str] | None = None  # the movable joints of TOOL's chain, as info lists them
    run: Run | None = None
    seconds: float = 0.0

    @property
    def refusal(self) -> str | None:
        """The one-line error of an ``exit 2`` (of ``run``, or of ``info`` when no run was made)."""
        if self.run is not None:
            return self.run.err.strip() if self.run.code == 2 else None
        return self.info_err.strip() if self.info_code == 2 else None

    @property
    def tracebacks(self) -> int:
        return (self.info_err + (self.run.out + self.run.err if self.run else "")).count("Traceback")


def _call(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code if isinstance(exc.code, int) else 2
        except Exception:  # noqa: BLE001 - the test asserts there is none
            traceback.print_exc(file=err)
            code = -1
    return code, out.getvalue(), err.getvalue()


def choose_tool(info: dict) -> str | None:
    """TOOL: the end of the longest chain among the tools of ``info --json`` (the last of them)."""
    tools = info["tools"]
    if not tools:
        return None
    most = max(t["joints"] for t in tools)
    return [t["frame"] for t in tools if t["joints"] == most][-1]


def choose_joints(chain_info: dict) -> tuple[str, str]:
    """(J, K) from ``info --ee TOOL --json``: the middle one of the chain's joints whose origin has
    a length (a link to lengthen: fixed joints too), and the chain's last movable joint."""
    movable = {j["name"] for j in chain_info["joints"]}
    long = [c["joint"] for c in chain_info["chain"] if c["length"] > 0]
    last = [c["joint"] for c in chain_info["chain"] if c["joint"] in movable][-1]
    return (long[len(long) // 2] if long else last), last


HINT = re.compile(r"; use (--task \S+(?: --normal [xyz])?)")


@cache
def outcome(rel: str) -> Outcome:
    """``info`` and a short ``run`` of one file (cached: once per process)."""
    begin = time.perf_counter()
    path = str(ROBOTS / rel)
    code, text, err = _call(["info", path, "--json"])
    result = Outcome(rel, code, err, json.loads(text) if code == 0 else None)
    result.tool = choose_tool(result.info) if result.info else None
    if result.tool is not None:
        code, text, err = _call(["info", path, "--ee", result.tool, "--json"])
        chain_info = json.loads(text)
        result.chain = [j["name"] for j in chain_info["joints"]]
        j, k = result.joints = choose_joints(chain_info)
        wear = ["--wear", f"--scale {j}=1.02 --offset {k}=0,0.003,0"]
        result.run = _run([*_flags(rel, result.tool), *wear, "--task", "position"], _workdir() / _name(rel))
    result.seconds = time.perf_counter() - begin
    return result


@cache
def hinted(rel: str) -> Run | None:
    """The run a refusal of :func:`outcome` suggests (``use --task ...``), on the file itself (no
    wear: a worn planar chain may leave its plane, which no task can follow); ``None`` without one."""
    first = outcome(rel)
    hint = HINT.search(first.refusal or "")
    if hint is None:
        return None
    return _run([*_flags(rel, first.tool), *hint.group(1).split()], _workdir() / f"{_name(rel)}__hinted")


def _flags(rel: str, tool: str) -> list[str]:
    return [
        "--nominal",
        str(ROBOTS / rel),
        "--ee",
        tool,
        "--samples",
        str(SAMPLES),
        "--max-trials",
        str(TRIALS),
    ]


def _name(rel: str) -> str:
    return rel.replace("/", "__")


def _run(flags: list[str], directory: Path) -> Run:
    code, out, err = _call(["run", *flags, "--out", str(directory)])
    return Run(flags, code, out, err, directory)


@cache
def _workdir() -> Path:
    path = Path(tempfile.mkdtemp(prefix="ilc-pin-zoo-"))
    import atexit

    atexit.register(shutil.rmtree, path, True)
    return path


def survey() -> list[Outcome]:
    """:func:`outcome` of every file."""
    return [outcome(rel) for rel in urdf_files()]


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def tool_position(urdf: Path, tool: str, names: list[str], q: np.ndarray) -> np.ndarray:
    """The world position [m] of frame ``tool`` (its body frame if one has that name) by
    Pinocchio's default parser of ``urdf``: the joints ``names`` at ``q``, every other joint at 0
    projected onto its bounds (continuous: angle 0), then every mimic follower set to
    ``multiplier * leader + offset`` as the file's ``<mimic>`` says."""
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    angles = {}
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 1:
            k = jm.idx_q
            angles[model.names[j]] = min(max(0.0, model.lowerPositionLimit[k]), model.upperPositionLimit[k])
        elif jm.nq == 2 and jm.nv == 1:
            angles[model.names[j]] = 0.0
    angles.update(zip(names, (float(v) for v in q), strict=True))
    for joint in ET.parse(urdf).getroot().findall("joint"):
        mimic = joint.find("mimic")
        if mimic is not None and mimic.get("joint") in angles and joint.get("name") in angles:
            lead = angles[mimic.get("joint")]
            angles[joint.get("name")] = float(mimic.get("multiplier", 1)) * lead + float(
                mimic.get("offset", 0)
            )
    q_full = pin.neutral(model)
    for name, value in angles.items():
        jm = model.joints[model.getJointId(name)]
        if jm.nq == 2:
            q_full[jm.idx_q : jm.idx_q + 2] = math.cos(value), math.sin(value)
        else:
            q_full[jm.idx_q] = value
    pin.framesForwardKinematics(model, data, q_full)
    ids = [i for i, f in enumerate(model.frames) if f.name == tool]
    body = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    return data.oMf[(body or ids)[0]].translation.copy()
