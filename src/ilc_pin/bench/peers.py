"""The peers the IK is measured against: SciPy SLSQP on the paper's problem (Eqs. 9-13) and pink.
Imported lazily; a missing one raises :class:`~ilc_pin.errors.ConfigurationError` with the
install command."""

from __future__ import annotations

import importlib

import numpy as np
import pinocchio as pin

from ..errors import ConfigurationError
from ..task import pose_to_se3
from .problems import REST, TOL, Problem

__all__ = ["PEERS", "import_peer", "pink_solver", "slsqp_solver"]

PEERS = {"scipy": "scipy", "pink": "pin-pink"}
"""Peer modules and the distributions that provide them."""


def import_peer(module: str):
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        dist = PEERS[module.split(".")[0]]
        raise ConfigurationError(
            f"the benchmark peer {dist} is not installed ({exc}); "
            f"pip install 'ilc_pin[bench]' (or: pip install {dist})"
        ) from None


def _constraint(problem: Problem, model, data, frame):
    """The task equality ``F(theta) (-) y`` and its Jacobian, written with Pinocchio."""
    if problem.task.name == "pose":

        def make(y):
            target = pose_to_se3(y)

            def fun(q):
                pin.framesForwardKinematics(model, data, q)
                return pin.log6(target.actInv(data.oMf[frame])).vector

            def jac(q):
                pin.computeJointJacobians(model, data, q)
                delta = target.actInv(pin.updateFramePlacement(model, data, frame))
                return pin.Jlog6(delta) @ pin.getFrameJacobian(model, data, frame, pin.LOCAL).reshape(6, -1)

            return fun, jac

        return make
    dim = problem.task.dim

    def make(y):
        y = np.asarray(y, dtype=float)

        def fun(q):
            pin.framesForwardKinematics(model, data, q)
            return data.oMf[frame].translation[:dim] - y

        def jac(q):
            return pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:dim]

        return fun, jac

    return make


def slsqp_solver(problem: Problem, analytic: bool):
    """``solve(y, theta0) -> (theta, iterations)``: SciPy SLSQP on Eqs. 9-13."""
    optimize = import_peer("scipy.optimize")
    robot = problem.robot
    model = robot.model
    data = model.createData()
    make = _constraint(problem, model, data, robot.frame_id)
    bounds = optimize.Bounds(robot.lower, robot.upper)

    def cost(q):
        d = q - REST
        return float(d @ d)

    def grad(q):
        return 2.0 * (q - REST)

    def solve(y, theta0):
        fun, jac = make(y)
        con = {"type": "eq", "fun": fun, "jac": jac} if analytic else {"type": "eq", "fun": fun}
        out = optimize.minimize(
            cost,
            theta0,
            jac=grad,
            bounds=bounds,
            constraints=[con],
            method="SLSQP",
            options={"ftol": 1e-12, "maxiter": 200},
        )
        return out.x, int(out.nit)

    return solve


def pink_solver(problem: Problem):
    """``solve(y, theta0) -> (theta, iterations)``: pink's differential IK iterated to rest."""
    pink = import_peer("pink")
    tasks = import_peer("pink.tasks")
    limits = import_peer("pink.limits")
    robot = problem.robot
    model = robot.model
    data = model.createData()
    if problem.task.name == "pose":
        frame_task = tasks.FrameTask(robot.frame_name, position_cost=1.0, orientation_cost=1.0)
    else:
        frame_task = tasks.FrameTask(robot.frame_name, position_cost=[1.0, 1.0, 0.0], orientation_cost=0.0)
    posture = tasks.PostureTask(cost=1e-3)
    posture.set_target(np.full(robot.nq, REST))
    limit = limits.ConfigurationLimit(model)
    dim = problem.task.dim

    def residual(transform, y, target):
        if problem.task.name == "pose":
            return float(np.linalg.norm(pin.log6(target.actInv(transform)).vector))
        return float(np.linalg.norm(transform.translation[:dim] - y))

    def solve(y, theta0):
        if problem.task.name == "pose":
            target = pose_to_se3(y)
        else:
            target = pin.SE3(np.eye(3), np.array([y[0], y[1], 0.0]))
        frame_task.set_target(target)
        config = pink.Configuration(model, data, np.array(theta0, dtype=float))
        res = residual(config.get_transform_frame_to_world(robot.frame_name), y, target)
        it = 0
        for it in range(1, 51):  # noqa: B007 - reported
            v = pink.solve_ik(
                config, [frame_task, posture], 1.0, solver="proxqp", limits=[limit], safety_break=False
            )
            config.integrate_inplace(v, 1.0)
            new = residual(config.get_transform_frame_to_world(robot.frame_name), y, target)
            stalled = new > 0.9 * res
            res = new
            if res <= TOL or stalled:
                break
        return np.array(config.q), it

    return solve
