"""The lifted model of a timed trial: how a change of the desired poses changes the measured ones,
``delta y = G delta y_des`` (all samples at once), for a model of the robot (the nominal URDF's
kinematics and inertias under a joint servo, :class:`~ilc_pin.dynamics.ServoPlant`).

Three factors, sample by sample::

    G[i, j] = J(q_i) Psi[i, j] K_j            (m x m blocks; i, j = 0 .. N-1)

* ``K_j = d theta_j / d y_des_j`` (nq x m): the IK's sensitivity at the command of sample ``j``,
  the weighted right inverse ``W^-1 J_F^T (J_F W^-1 J_F^T)^-1`` of the task Jacobian on the
  joints ``F`` not at a position bound (Eq. 9's weights ``W``; the curvature of the task is left
  out: first order);
* ``Psi[i, j] = d q(t_i) / d theta_j`` (nq x nq): the servo loop's response at sample time ``t_i``
  to a change of the command at ``t_j``, from the linearisation of the simulated closed loop along
  the trial (:func:`joint_response`);
* ``J(q_i)`` (m x nq): the task Jacobian at the model's joints at ``t_i`` (the task's error
  coordinates: world positions for ``xy``/``position``, the tool-frame twist for ``pose``).

``Psi`` is causal (``Psi[i, j] = 0`` for ``t_j`` later than ``t_i`` minus the delay, but for the
interpolation) and time-varying (the inertia, the Coriolis terms and the Jacobian change along
the trial): a single-input single-output filter per coordinate cannot represent it (measured on a
fast Panda circle: such a model stalls learning at 0.1 mm where this one reaches 0.03 mm).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..dynamics import ServoTrajectory

__all__ = ["ik_sensitivity", "joint_response", "lifted_model"]


def joint_response(model: pin.Model, traj: ServoTrajectory, t: np.ndarray, delay: float) -> np.ndarray:
    """``Psi`` (N, nq, N, nq): ``d q(t_i) / d theta_j`` along the simulated trial ``traj`` of the
    robot ``model`` (the one the servo drives), from its semi-implicit Euler steps linearised::

        tau = Kp (r - q) + Kd (dr - dq) + g(q)          (clipped joints: d tau = 0)
        d ddq = A_q d q + A_v d dq + M^-1 d tau          (Pinocchio's computeABADerivatives)
        d dq+ = d dq + h d ddq,   d q+ = d q + h d dq+

    with ``d r = (1 - w) d theta_k + w d theta_(k+1)`` and ``d dr = (d theta_(k+1) - d theta_k) /
    (t_(k+1) - t_k)`` for the command segment ``k`` and weight ``w`` of the delayed time
    ``s - delay`` at each step (the first command before it, the last one held after). The
    robot starts at rest at the first command: ``d q(0) = d theta_0``."""
    data = model.createData()
    n_samples, nq = len(t), model.nq
    cols = n_samples * nq
    sq = np.zeros((nq, cols))
    sv = np.zeros((nq, cols))
    sq[:, :nq] = np.eye(nq)  # q(0) = theta_0
    out = np.zeros((n_samples, nq, cols))
    out[0] = sq
    kp, kd = traj.kp, traj.kd
    tau_limit = np.array(model.effortLimit, dtype=float)
    tau_limit = np.where(tau_limit > 0, tau_limit, np.inf)
    sample_at = {int(k): i for i, k in enumerate(traj.sample_index)}
    for k in range(len(traj.s) - 1):
        h = float(traj.s[k + 1] - traj.s[k])
        q, v, tau = traj.q[k], traj.dq[k], traj.tau[k]
        pin.computeABADerivatives(model, data, q, v, tau)
        a_q, a_v, m_inv = data.ddq_dq, data.ddq_dv, data.Minv
        m_inv = np.triu(m_inv) + np.triu(m_inv, 1).T
        g_q = pin.computeGeneralizedGravityDerivatives(model, data, q)
        free = (np.abs(tau) < tau_limit)[:, None]
        u = traj.s[k] - delay
        seg, w, slope = _segment(t, u)
        # d tau = -(Kp - dg/dq) d q - Kd d v + Kp d r + Kd d dr   (rows of clipped joints zeroed)
        d_tau = -(kp - g_q) @ sq - kd @ sv
        c0, c1 = seg * nq, (seg + 1) * nq
        d_tau[:, c0 : c0 + nq] += kp * (1.0 - w) - kd * slope
        if seg + 1 < n_samples:
            d_tau[:, c1 : c1 + nq] += kp * w + kd * slope
        d_tau *= free
        d_acc = a_q @ sq + a_v @ sv + m_inv @ d_tau
        sv = sv + h * d_acc
        sq = sq + h * sv
        i = sample_at.get(k + 1)
        if i is not None:
            out[i] = sq
    return out.reshape(n_samples, nq, n_samples, nq)


def _segment(t: np.ndarray, u: float) -> tuple[int, float, float]:
    """``(k, w, slope)`` of the delayed time ``u``: the command ``(1 - w) theta_k + w theta_(k+1)``
    and its velocity ``slope (theta_(k+1) - theta_k)``; before the first sample ``(0, 0, 0)``,
    after the last ``(N-1, 0, 0)``."""
    if u < t[0]:
        return 0, 0.0, 0.0
    if u >= t[-1]:
        return len(t) - 1, 0.0, 0.0
    k = int(np.searchsorted(t, u, side="right")) - 1
    dt = float(t[k + 1] - t[k])
    return k, float((u - t[k]) / dt), 1.0 / dt


def ik_sensitivity(
    jac: np.ndarray, theta: np.ndarray, lower, upper, weights, tol: float = 1e-7
) -> np.ndarray:
    """``K`` (nq, m) = ``d theta / d y_des`` of the IK at ``theta`` with task Jacobian ``jac``
    (m, nq): the ``W``-weighted right inverse on the joints farther than ``tol`` from a bound
    (the others do not move); zero when those joints cannot span the task (a singular ``J_F``)."""
    free = (theta - lower > tol) & (upper - theta > tol)
    k = np.zeros((len(theta), jac.shape[0]))
    if not free.any():
        return k
    w_inv = 1.0 / np.maximum(np.asarray(weights, float)[free], 1e-12)
    jf = jac[:, free]
    gram = (jf * w_inv) @ jf.T
    try:
        k[free] = (w_inv[:, None] * jf.T) @ np.linalg.inv(gram)
    except np.linalg.LinAlgError:
        return np.zeros_like(k)
    return k


def lifted_model(psi: np.ndarray, jac_model: np.ndarray, k_ik: np.ndarray) -> np.ndarray:
    """``G`` (N m, N m) from ``Psi`` (N, nq, N, nq), the task Jacobians at the model's joints
    ``jac_model`` (N, m, nq) and the IK sensitivities ``k_ik`` (N, nq, m): ``G[i, j] = J_i Psi[i, j]
    K_j``, rows and columns sample-major (``m i + c``)."""
    n, m = jac_model.shape[0], jac_model.shape[1]
    g = np.einsum("iac,icjd,jdb->iajb", jac_model, psi, k_ik, optimize=True)
    return g.reshape(n * m, n * m)
