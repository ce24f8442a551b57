"""Calibration from a measurement campaign: markers on a link, measured by a tracker in its own
frame, at static postures; the tracker's frame and the markers known to a few centimetres.

Data: postures ``j = 1..N`` (joints ``theta_j``), markers ``k = 1..K`` fixed on the link ``L``,
their measured positions ``y_jk`` in the tracker's frame [m] (NaN: not measured; position only,
a marker's orientation is not used). Model::

    y_jk = T_b (F_L(theta_j; p) m_k)            T_b = (R_b, t_b): the robot's base frame in the
                                                tracker's frame; F_L: the link's placement in the
                                                base frame with the chain parameters p of
                                                ilc_pin.calibration; m_k: marker k in L [m]

Unknowns: ``p`` (the joint origins' translations and zero offsets, :func:`chain_parameters`), the
base ``T_b`` (6) and the markers (3 K). Linearised with the base perturbed on the right,
``T_b exp6(delta)`` (``delta`` in the base frame's axes), and exact derivatives::

    dy/dp     = R_b R_L (C_v - [m_k]x C_w)        C = (C_v; C_w) (6, P): the link's LOCAL twist per
                                                  parameter (Pinocchio's kinematic regressor)
    dy/ddelta = R_b [I, -[x_jk]x] Jexp6(delta)    x_jk = F_L m_k, in the base frame
    dy/dm_k   = R_b R_L

Steps (:func:`calibrate_campaign`):

1. **Registration** (unless a base is given): ``T_b`` from a closed-form point-set registration
   (Kabsch; Umeyama's scale checks the units) of the nominal model's marker guesses ``F_L m_k`` to
   the measured points, the guesses starting at the link's origin; then alternately the markers
   (linear least squares given ``T_b``) and ``T_b`` (Kabsch), 20 rounds.
2. **Nominal fit**: ``T_b`` and the markers by least squares with ``p = 0``
   (``scipy.optimize.least_squares``, Levenberg-Marquardt, the Jacobian above). A residual above
   25 mm rms here is a failed registration (wrong link, joints in degrees, a wrong joint order).
3. **Identifiability**: the base and the markers are always fitted (their numerically determined
   directions); the joint parameters' directions follow :func:`determine_directions` on their
   Jacobian with the base's and the markers' columns projected out, so a joint direction that a
   base or marker change reproduces exactly (the first joint's origin and zero offset against the
   base, the last joint's zero offset and its translation along its axis against the markers) has
   a zero singular value, is reported and stays at the nominal.
4. **Calibrated fit**: everything together from the nominal fit. Standard errors
   ``sqrt(diag(sigma^2 B (J^T J)^-1 B^T))`` from the Jacobian ``J`` along the fitted directions
   ``B`` at the solution, ``sigma`` the residual's noise level per coordinate.
5. **Outliers**: postures whose residual (rms over their markers) exceeds 5 robust standard
   deviations are reported; left out (and everything refitted once) only when asked.
6. **Validation** (``folds`` = K >= 2): postures dealt into K folds (posture ``i`` of the used
   ones in fold ``i mod K``); each fold scored with the nominal and the calibrated model fitted
   (registration included) without it. When the calibrated model is worse on the held-out
   postures than the nominal, the weakest joint directions are dropped one at a time until it is
   not (none left: the nominal joints), and the final model keeps that many.

Residual norms: ``rms = sqrt(mean ||y_pred - y||^2)`` over the measured points [m] (per marker,
or over all).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .calibration import (
    CalibrationError,
    Directions,
    Finding,
    Parameter,
    _Model,
    determination,
    determine_directions,
    findings,
    noise_level,
    outlier_mask,
)
from .robot import Robot

__all__ = [
    "CampaignCalibration",
    "RegistrationError",
    "Validation",
    "calibrate_campaign",
    "kabsch",
    "predict_markers",
    "random_postures",
]

_FAILED = 0.025  # [m] rms with the nominal joints beyond which the registration failed
_SCALE = (0.5, 2.0)  # Umeyama's scale outside this: the tracker's units are not the model's
_ROUNDS = 20  # alternations of markers and base after the first registration


class RegistrationError(CalibrationError):
    """The tracker's frame cannot be registered to the model's (degenerate postures, units, or a
    residual too large for the nominal model)."""


@dataclass(frozen=True)
class Validation:
    """K-fold scores on held-out postures [m], per marker and overall.

    Attributes:
        folds: K.
        nominal, calibrated: rms per marker (K,) of the held-out residuals.
        rms_nominal, rms_calibrated: over every held-out point.
        available: joint directions the full data determine; ``kept``: how many the final model
            keeps (fewer when the calibrated model was worse than the nominal held out).
        first_calibrated: the calibrated model's overall held-out rms with every available
            direction (before any was dropped).
    """

    folds: int
    nominal: np.ndarray
    calibrated: np.ndarray
    rms_nominal: float
    rms_calibrated: float
    available: int
    kept: int
    first_calibrated: float

    @property
    def dropped(self) -> int:
        return self.available - self.kept


@dataclass(frozen=True)
class _Fit:
    """One fit: joint changes, base, markers and the residuals at every posture."""

    change: np.ndarray  # (P,)
    base: pin.SE3
    markers: np.ndarray  # (K, 3) in the link frame [m]
    residual: np.ndarray  # (N, K, 3) [m], NaN where not measured
    directions: Directions | None  # of the joint parameters (None: the nominal fit)
    nuisance: Directions
    std: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (P + 6 + 3K,)
    identifiable: Directions | None = None  # every numerically determined joint direction
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (P, P) of the joints'


@dataclass(frozen=True)
class CampaignCalibration:
    """The result of :func:`calibrate_campaign`.

    Attributes:
        parameters: the chain's parameters to the marker link (:func:`chain_parameters`).
        change, std_error, identified: per parameter [m or rad] (std NaN where not identified):
            identified when its own direction lies in the span of the directions moved (the rule
            of :mod:`ilc_pin.calibration`).
        identifiable: per parameter, whether its direction lies in the span the postures
            determine numerically, whatever the noise (not: redundant with the base, the markers
            or other joints' parameters; identifiable but not identified: a direction through it
            lies below 3 noise levels).
        determined: joint directions moved (after validation).
        covariance: (P, P) of the joint parameters' estimate [m or rad squared]; ``directions``
            the joint directions moved.
        base: the robot base frame in the tracker's frame; ``base_std`` (6,): standard errors of
            its right perturbation ``delta`` (translation [m], rotation [rad], base frame axes).
        markers: (K, 3) in the link frame [m]; ``markers_std`` (K, 3).
        base_nominal, markers_nominal: the nominal fit's (``p = 0``).
        noise: residual noise level per coordinate [m].
        fit_nominal, fit_calibrated: rms per marker (K,) [m] on the postures used.
        rms_fit_nominal, rms_fit_calibrated: over every point used [m].
        per_posture: (N,) residual rms over each posture's markers [m], calibrated fit.
        used: (N,) the postures fitted; ``outliers``: indices of the postures flagged;
            ``dropped``: whether they were left out.
        registration: ``"closed form"`` or ``"given"``; ``scale``: Umeyama's scale (1 when given).
        validation: the K-fold scores, or None.
        robot: the calibrated robot (its frame the marker link).
    """

    parameters: tuple[Parameter, ...]
    change: np.ndarray
    std_error: np.ndarray
    identified: np.ndarray
    identifiable: np.ndarray
    determined: int
    covariance: np.ndarray
    directions: Directions
    base: pin.SE3
    base_std: np.ndarray
    markers: np.ndarray
    markers_std: np.ndarray
    base_nominal: pin.SE3
    markers_nominal: np.ndarray
    noise: float
    fit_nominal: np.ndarray
    fit_calibrated: np.ndarray
    rms_fit_nominal: float
    rms_fit_calibrated: float
    per_posture: np.ndarray
    used: np.ndarray
    outliers: tuple[int, ...]
    dropped: bool
    registration: str
    scale: float
    validation: Validation | None
    robot: Robot

    def findings(self) -> list[Finding]:
        """What changed beyond its uncertainty (:func:`ilc_pin.calibration.findings`)."""
        return findings(self.parameters, self.change, self.covariance, self.directions)

    def determination(self) -> list[str]:
        """How the postures determine each joint parameter
        (:func:`ilc_pin.calibration.determination`)."""
        return determination(self.parameters, self.change, self.directions)

    @property
    def redundant(self) -> list[Parameter]:
        """The joint parameters these postures cannot identify (redundant: kept at the nominal
        when no moved direction touches them; the base or the markers take what they do)."""
        return [p for p, i in zip(self.parameters, self.identifiable, strict=True) if not i]

    @property
    def weak(self) -> list[Parameter]:
        """Identifiable joint parameters not identified at this noise level."""
        return [
            p
            for p, i, j in zip(self.parameters, self.identifiable, self.identified, strict=True)
            if i and not j
        ]


# ---------------------------------------------------------------------------- kinematics
def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[pin.SE3, float, np.ndarray]:
    """``(T, s, d)``: the rigid transform ``T`` minimising ``sum ||T x_i - y_i||^2`` over the point
    pairs ``source`` (n, 3) -> ``target`` (n, 3) (Kabsch: ``S = sum (y_i - ybar)(x_i - xbar)^T =
    U D V^T``, ``R = U diag(1, 1, det(U V^T)) V^T``, ``t = ybar - R xbar``), Umeyama's scale
    ``s = tr(D diag(1, 1, +-1)) / sum ||x_i - xbar||^2`` and the singular values ``d`` of ``S``
    (``d_2 ~ 0``: points on a line, the rotation about it undetermined)."""
    xbar, ybar = source.mean(axis=0), target.mean(axis=0)
    x, y = source - xbar, target - ybar
    u, d, vt = np.linalg.svd(y.T @ x)
    sign = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(u @ vt)) or 1.0)])
    rotation = u @ sign @ vt
    spread = float(np.sum(x**2))
    scale = float(np.sum(d * np.diag(sign)) / spread) if spread > 0 else float("nan")
    return pin.SE3(rotation, ybar - rotation @ xbar), scale, d


def _apply(transform: pin.SE3, points: np.ndarray) -> np.ndarray:
    """``transform`` applied to the rows of ``points`` (n, 3)."""
    return points @ transform.rotation.T + transform.translation


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class _Markers:
    """The residuals ``T_b F_L(theta; p) m_k - y`` and their Jacobian, for the measured points."""

    def __init__(self, robot: Robot, theta: np.ndarray, y: np.ndarray):
        self.work = _Model(robot)
        self.theta, self.y = theta, y
        self.measured = np.isfinite(y).all(axis=2)  # (N, K)
        self.n_par = len(self.work.params)
        self.n_markers = y.shape[1]

    @property
    def n_nuisance(self) -> int:
        return 6 + 3 * self.n_markers

    def links(self, p: np.ndarray, rows: np.ndarray, jacobian: bool):
        """The link's placements at the postures ``rows`` and (jacobian) its twists (6, P)."""
        self.work.set(p)
        out = []
        for j in rows:
            pose = pin.SE3(self.work.placement(self.theta[j]))
            out.append((pose, self.work.twists() if jacobian else None))
        return out

    def residuals(self, p, base, markers, rows, delta=None, jacobian=False):
        """``(r (M,), J (M, P + 6 + 3K) or None)`` over the measured points of ``rows``, with the
        base ``base exp6(delta)`` (the Jacobian's base columns are with respect to ``delta``)."""
        delta = np.zeros(6) if delta is None else delta
        tb = base * pin.exp6(delta)
        rb = tb.rotation
        jexp = pin.Jexp6(delta) if jacobian else None
        rs, js = [], []
        for j, (pose, twists) in zip(rows, self.links(p, rows, jacobian), strict=True):
            for k in np.flatnonzero(self.measured[j]):
                x = pose.translation + pose.rotation @ markers[k]
                rs.append(tb.act(x) - self.y[j, k])
                if not jacobian:
                    continue
                row = np.zeros((3, self.n_par + self.n_nuisance))
                rl = rb @ pose.rotation
                row[:, : self.n_par] = rl @ (twists[:3] - _skew(markers[k]) @ twists[3:])
                row[:, self.n_par : self.n_par + 6] = rb @ np.hstack([np.eye(3), -_skew(x)]) @ jexp
                col = self.n_par + 6 + 3 * k
                row[:, col : col + 3] = rl
                js.append(row)
        r = np.concatenate(rs) if rs else np.zeros(0)
        return r, (np.vstack(js) if js else np.zeros((0, self.n_par + self.n_nuisance))) if jacobian else None

    def all_residuals(self, p, base, markers) -> np.ndarray:
        """(N, K, 3) at every posture [m], NaN where not measured."""
        out = np.full(self.y.shape, np.nan)
        for j, (pose, _) in enumerate(self.links(p, np.arange(len(self.theta)), False)):
            x = pose.translation + markers @ pose.rotation.T  # (K, 3)
            out[j] = _apply(base, x) - self.y[j]
        out[~self.measured] = np.nan
        return out


def predict_markers(robot: Robot, theta: np.ndarray, base: pin.SE3, markers: np.ndarray) -> np.ndarray:
    """``T_b F_L(theta_j) m_k`` (N, K, 3) [m]: where the tracker sees the markers of ``robot``'s
    frame (the marker link) at the postures ``theta`` (N, nq)."""
    out = np.empty((len(theta), len(markers), 3))
    for j, q in enumerate(np.asarray(theta, float)):
        pose = robot.placement(q)
        out[j] = _apply(base, _apply(pose, markers))
    return out


def random_postures(robot: Robot, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` postures (n, nq) drawn uniformly within ``robot``'s bounds (an unbounded joint within
    [-pi, pi]) [rad or m]."""
    lower = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    upper = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return rng.uniform(lower, upper, size=(n, robot.nq))


# ---------------------------------------------------------------------------- steps
def _markers_given(model: _Markers, rows: np.ndarray, links, base: pin.SE3) -> np.ndarray:
    """The markers (K, 3) given the base: ``R_L m_k = R_b^T (y - t_b) - p_L`` in least squares
    (the mean over the postures measuring marker k; zero for a marker never measured)."""
    markers = np.zeros((model.n_markers, 3))
    for k in range(model.n_markers):
        local = [
            pose.rotation.T @ (base.actInv(model.y[j, k]) - pose.translation)
            for j, (pose, _) in zip(rows, links, strict=True)
            if model.measured[j, k]
        ]
        if local:
            markers[k] = np.mean(local, axis=0)
    return markers


def _register(model: _Markers, rows: np.ndarray, base: pin.SE3 | None) -> tuple[pin.SE3, np.ndarray, float]:
    """Step 1: the base (unless given) and the markers from the nominal model (see the module
    docstring), and Umeyama's scale of the first registration (1 for a given base)."""
    links = model.links(np.zeros(model.n_par), rows, False)
    if base is not None:
        return base, _markers_given(model, rows, links, base), 1.0
    pairs = [(i, k) for i, j in enumerate(rows) for k in np.flatnonzero(model.measured[j])]
    target = np.array([model.y[rows[i], k] for i, k in pairs])
    markers = np.zeros((model.n_markers, 3))
    scale = 1.0
    for round_ in range(_ROUNDS + 1):
        source = np.array([links[i][0].act(markers[k]) for i, k in pairs])
        base, s, d = kabsch(source, target)
        if round_ == 0:
            scale = s
            if not d[0] > 0 or d[1] <= 1e-6 * d[0]:
                raise RegistrationError(
                    "registration failed: the marker link's positions at the postures lie on a line "
                    "(or coincide), so the tracker's frame is not determined; record postures that move "
                    "the link in space"
                )
            if not _SCALE[0] <= s <= _SCALE[1]:
                raise RegistrationError(
                    f"registration failed: the measured positions spread {s:.3g} times as far as the "
                    "model's (millimetres for metres? markers on another link?); give metres"
                )
        markers = _markers_given(model, rows, links, base)
    return base, markers, scale


def _nuisance(x: np.ndarray, base: pin.SE3, markers: np.ndarray) -> tuple[pin.SE3, np.ndarray]:
    return base * pin.exp6(x[:6]), markers + x[6:].reshape(-1, 3)


def _solve(fun, jac, n: int) -> np.ndarray:
    from scipy.optimize import least_squares

    if n == 0:
        return np.zeros(0)
    return least_squares(fun, np.zeros(n), jac=jac, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14).x


def _fit_nominal(model: _Markers, rows: np.ndarray, base: pin.SE3, markers: np.ndarray) -> _Fit:
    """Step 2 on the postures ``rows`` from the registration ``(base, markers)``: ``p = 0``."""
    p0 = np.zeros(model.n_par)
    _, a = model.residuals(p0, base, markers, rows, jacobian=True)
    nuisance = determine_directions(a[:, model.n_par :], np.zeros(len(a)), 0.0, significance=False)
    bn = nuisance.basis

    def fun(z):
        return model.residuals(p0, *_nuisance(bn @ z, base, markers), rows)[0]

    def jac(z):
        x = bn @ z
        m = markers + x[6:].reshape(-1, 3)
        return model.residuals(p0, base, m, rows, delta=x[:6], jacobian=True)[1][:, model.n_par :] @ bn

    base_n, markers_n = _nuisance(bn @ _solve(fun, jac, bn.shape[1]), base, markers)
    return _Fit(p0, base_n, markers_n, model.all_residuals(p0, base_n, markers_n), None, nuisance)


def _fit_calibrated(model: _Markers, rows: np.ndarray, nominal: _Fit, limit: int | None) -> _Fit:
    """Steps 3 and 4 on the postures ``rows`` from the ``nominal`` fit (at most ``limit`` joint
    directions), with the standard errors."""
    n_par = model.n_par
    r, a = model.residuals(nominal.change, nominal.base, nominal.markers, rows, jacobian=True)
    a_p, a_n = a[:, :n_par], a[:, n_par:]
    nuisance = determine_directions(a_n, r, 0.0, significance=False)
    q = np.linalg.svd(a_n * nuisance.scale, full_matrices=False)[0][:, : nuisance.count]
    rms0 = float(np.sqrt(np.mean(r**2))) if r.size else 0.0
    a_seen, r_seen = a_p - q @ (q.T @ a_p), r - q @ (q.T @ r)  # what the nuisance cannot explain
    joints = determine_directions(a_seen, r_seen, 1e-9 * rms0, used=nuisance.count)
    numeric = determine_directions(a_seen, r_seen, 0.0, significance=False)
    if limit is not None:
        joints = joints.limited(limit)
    bp, bn = joints.basis, nuisance.basis
    kp = bp.shape[1]

    def split(z):
        return bp @ z[:kp], bn @ z[kp:]

    def fun(z):
        p, x = split(z)
        return model.residuals(p, *_nuisance(x, nominal.base, nominal.markers), rows)[0]

    def jac(z):
        p, x = split(z)
        m = nominal.markers + x[6:].reshape(-1, 3)
        j = model.residuals(p, nominal.base, m, rows, delta=x[:6], jacobian=True)[1]
        return np.hstack([j[:, :n_par] @ bp, j[:, n_par:] @ bn])

    p, x = split(_solve(fun, jac, kp + bn.shape[1]))
    base, markers = _nuisance(x, nominal.base, nominal.markers)
    # standard errors along the directions fitted, at the solution
    r, a = model.residuals(p, base, markers, rows, jacobian=True)
    basis = np.zeros((n_par + model.n_nuisance, kp + bn.shape[1]))
    basis[:n_par, :kp], basis[n_par:, kp:] = bp, bn
    jb = a @ basis
    cov = basis @ np.linalg.pinv(jb.T @ jb) @ basis.T * noise_level(r, basis.shape[1]) ** 2
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    residual = model.all_residuals(p, base, markers)
    return _Fit(p, base, markers, residual, joints, nuisance, std, numeric, cov[:n_par, :n_par])


def _rms(residual: np.ndarray) -> tuple[np.ndarray, float]:
    """``(per marker (K,), overall)`` rms of the point residuals (n, K, 3) [m], NaN ignored."""
    sq = np.sum(residual**2, axis=2)  # (n, K), NaN where not measured
    with np.errstate(invalid="ignore"):
        counts = np.isfinite(sq).sum(axis=0)
        per = np.sqrt(np.where(counts > 0, np.nansum(sq, axis=0) / np.maximum(counts, 1), np.nan))
    total = int(np.isfinite(sq).sum())
    return per, float(np.sqrt(np.nansum(sq) / total)) if total else float("nan")


def _validate(model: _Markers, rows: np.ndarray, folds: int, base: pin.SE3 | None, available: int):
    """Step 6: the K-fold scores and the number of joint directions the final model keeps."""
    if not 2 <= folds <= len(rows):
        raise CalibrationError(
            f"--validate {folds}: need 2 to {len(rows)} folds (the postures used); K = 5 is usual"
        )
    fold_of = np.arange(len(rows)) % folds
    prepared, held_nominal = [], []
    for f in range(folds):
        train, test = rows[fold_of != f], rows[fold_of == f]
        nominal = _fit_nominal(model, train, *_register(model, train, base)[:2])
        prepared.append((train, test, nominal))
        held_nominal.append(nominal.residual[test])
    per_nominal, rms_nominal = _rms(np.concatenate(held_nominal))
    limit, first = available, None
    while True:
        held = np.concatenate(
            [
                _fit_calibrated(model, train, nominal, limit).residual[test]
                for train, test, nominal in prepared
            ]
        )
        per_cal, rms_cal = _rms(held)
        first = rms_cal if first is None else first
        if rms_cal <= rms_nominal or limit == 0:
            break
        limit -= 1
    if limit == 0:  # the nominal joints: the same model as the nominal fit
        per_cal, rms_cal = per_nominal, rms_nominal
    return Validation(folds, per_nominal, per_cal, rms_nominal, rms_cal, available, limit, first)


def calibrate_campaign(
    robot: Robot,
    theta: np.ndarray,
    y: np.ndarray,
    *,
    base: pin.SE3 | None = None,
    folds: int = 0,
    drop_outliers: bool = False,
) -> CampaignCalibration:
    """Calibrate ``robot`` (its frame: the link carrying the markers) from a campaign: joints
    ``theta`` (N, nq) [rad or m] and marker positions ``y`` (N, K, 3) in the tracker's frame [m]
    (NaN: not measured); the steps of the module docstring.

    Args:
        base: the robot base frame in the tracker's frame to start from (default: registration).
        folds: K of the K-fold validation (0: none).
        drop_outliers: leave the outlying postures out (and fit again) instead of reporting them.

    Raises:
        CalibrationError: shapes that do not fit, fewer than 3 usable postures, bad ``folds``.
        RegistrationError: a registration that fails (see the module docstring).
    """
    theta, y = np.asarray(theta, dtype=float), np.asarray(y, dtype=float)
    if theta.ndim != 2 or theta.shape[1] != robot.nq or y.ndim != 3 or y.shape[0] != len(theta):
        raise CalibrationError(
            f"a campaign needs joints (N, {robot.nq}) and markers (N, K, 3); got {theta.shape} and {y.shape}"
        )
    if y.shape[1] == 0 or y.shape[2] != 3:
        raise CalibrationError(f"markers (N, K, 3) with K >= 1 expected; got {y.shape}")
    model = _Markers(robot, theta, y)
    usable = model.measured.any(axis=1) & np.isfinite(theta).all(axis=1)
    if usable.sum() < 3:
        raise CalibrationError(f"{int(usable.sum())} postures with a measured marker: at least 3 needed")
    used = usable.copy()
    outliers = np.zeros(len(theta), dtype=bool)
    for attempt in range(2):  # a fit, then once more without the outliers when asked
        rows = np.flatnonzero(used)
        start, markers0, scale = _register(model, rows, base)
        nominal = _fit_nominal(model, rows, start, markers0)
        fit_nominal, rms_nominal = _rms(nominal.residual[rows])
        if not rms_nominal <= _FAILED:
            raise RegistrationError(
                f"registration failed: with the nominal joints, the base and the markers fitted, the "
                f"residual is {1e3 * rms_nominal:.1f} mm rms (more than {1e3 * _FAILED:.0f} mm): markers "
                "not on this link? joints in degrees? a joint column misnamed?"
            )
        calibrated = _fit_calibrated(model, rows, nominal, None)
        if attempt == 0:
            per = _per_posture(calibrated.residual)
            outliers = outlier_mask(np.nan_to_num(per), usable, 1e-9 * rms_nominal) & usable
        if not (drop_outliers and outliers.any()) or attempt == 1:
            break
        used = usable & ~outliers
    validation = None
    if folds:
        validation = _validate(model, rows, folds, base, calibrated.directions.count)
        if validation.kept < validation.available:
            calibrated = _fit_calibrated(model, rows, nominal, validation.kept)
    return _result(model, rows, nominal, calibrated, used, outliers, drop_outliers, base, scale,
                   validation)  # fmt: skip


def _per_posture(residual: np.ndarray) -> np.ndarray:
    """(N,) rms over each posture's measured markers [m] (NaN: none measured)."""
    sq = np.sum(residual**2, axis=2)
    counts = np.isfinite(sq).sum(axis=1)
    return np.where(counts > 0, np.sqrt(np.nansum(sq, axis=1) / np.maximum(counts, 1)), np.nan)


def _result(model, rows, nominal, calibrated, used, outliers, dropped, base, scale, validation):
    """The :class:`CampaignCalibration` of the final fits."""
    n_par = model.n_par
    per = _per_posture(calibrated.residual)
    identified_n = calibrated.nuisance.identified
    std_n = np.where(identified_n, calibrated.std[n_par:], np.nan)
    fit_nominal, rms_nominal = _rms(nominal.residual[rows])
    fit_cal, rms_cal = _rms(calibrated.residual[rows])
    r = calibrated.residual[rows]
    return CampaignCalibration(
        parameters=tuple(model.work.params),
        change=calibrated.change,
        std_error=np.where(calibrated.directions.identified, calibrated.std[:n_par], np.nan),
        identified=calibrated.directions.identified,
        identifiable=calibrated.identifiable.identified,
        determined=calibrated.directions.count,
        covariance=calibrated.covariance,
        directions=calibrated.directions,
        base=calibrated.base,
        base_std=std_n[:6],
        markers=calibrated.markers,
        markers_std=std_n[6:].reshape(-1, 3),
        base_nominal=nominal.base,
        markers_nominal=nominal.markers,
        noise=noise_level(r[np.isfinite(r)], calibrated.directions.count + calibrated.nuisance.count),
        fit_nominal=fit_nominal,
        fit_calibrated=fit_cal,
        rms_fit_nominal=rms_nominal,
        rms_fit_calibrated=rms_cal,
        per_posture=per,
        used=used,
        outliers=tuple(int(j) for j in np.flatnonzero(outliers)),
        dropped=bool(dropped and outliers.any()),
        registration="given" if base is not None else "closed form",
        scale=scale,
        validation=validation,
        robot=model.work.robot_with(calibrated.change),
    )
