"""``ik_along_segment`` as it was at the start of session 4 (one Pinocchio FK, log6, Jacobian and
LAPACK solve per Newton iteration, SE3 objects per sample), kept as a test-only reference: the
faster ``kinematics.ik_along_segment`` must give the same verdicts, reasons and joint paths
(tests/robot/test_kinematics.py). Frozen: revolute joints only (degrees), as it was then,
sampling included (scipy's Slerp); the cold solve of a missing start is the module's own."""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack
from scipy.spatial.transform import Rotation, Slerp

from planner.model import geometry as geo
from planner.robot.kinematics import (
    JointPath,
    KinematicsOptions,
    RobotModel,
    _as_pose6,
    _check_q,
    _yoshikawa,
    solve_ik,
)

_MM = 1e-3
_EYE6 = np.eye(6)


def _newton(robot, oMdes, q, lo, hi, max_iter, tol_p, tol_r, damping, exact=True):
    model, data, fid = robot.model, robot.data, robot.frame_id
    eye = _EYE6 * damping
    q = q.copy()
    J = None
    for it in range(max_iter + 1):
        pin.forwardKinematics(model, data, q)
        iMd = pin.updateFramePlacement(model, data, fid).actInv(oMdes)
        err = pin.log6(iMd).vector
        if math.sqrt(err[0] ** 2 + err[1] ** 2 + err[2] ** 2) < tol_p and \
                math.sqrt(err[3] ** 2 + err[4] ** 2 + err[5] ** 2) < tol_r:
            if J is None:
                pin.computeJointJacobians(model, data, q)
                J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
            return q, True, J
        if it == max_iter:
            break
        pin.computeJointJacobians(model, data, q)
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL)
        Jl = pin.Jlog6(iMd.inverse()) @ J if exact else J
        x, info = lapack.dposv(Jl @ Jl.T + eye, err)[1:]
        if info != 0:
            x = np.linalg.lstsq(Jl @ Jl.T + eye, err, rcond=None)[0]
        q += Jl.T @ x
        np.minimum(np.maximum(q, lo, out=q), hi, out=q)
    return q, False, J


def segment_samples(pose_from, pose_to, convention: str, options: KinematicsOptions):
    a, b = _as_pose6(pose_from), _as_pose6(pose_to)
    Ra = geo.rotation_from_euler(a[3:], convention)
    Rb = geo.rotation_from_euler(b[3:], convention)
    rots = Rotation.from_matrix(np.stack([Ra, Rb]))
    angle = math.degrees((rots[0].inv() * rots[1]).magnitude())
    dist = float(np.linalg.norm(b[:3] - a[:3]))
    n = max(1, math.ceil(max(dist / options.eef_step_mm, angle / options.eef_step_deg) - 1e-9))
    s = np.linspace(0.0, 1.0, n + 1)
    P = a[:3] + s[:, None] * (b[:3] - a[:3])
    R = Slerp([0.0, 1.0], rots)(s).as_matrix()
    return s, P, R


def reference_ik_along_segment(robot: RobotModel, pose_from, pose_to, q_start,
                               options: KinematicsOptions | None = None) -> JointPath:
    options = options or KinematicsOptions()
    s, P, R = segment_samples(pose_from, pose_to, robot.convention, options)
    n = robot.nq
    if q_start is None:
        q0 = solve_ik(robot, pose_from, None, options)
        if q0 is None:
            return JointPath(False, np.zeros((0, n)), s[:0], 0.0, 0.0,
                             "the start pose is unreachable", 0.0, 604)
    else:
        q0 = _check_q(robot, q_start)
    lo, hi = np.radians(robot.lower_deg), np.radians(robot.upper_deg)
    tol_p, tol_r = options.tol_mm * _MM, math.radians(options.tol_deg)
    jump = math.radians(options.max_joint_step_deg)
    bR = robot.base_inv.rotation
    bt = robot.base_inv.translation
    tR_inv = robot.tcp_inv.rotation
    tt_inv = robot.tcp_inv.translation
    Rm = np.einsum("ij,kjl,lm->kim", bR, R, tR_inv)
    pm = (P * _MM) @ bR.T + bt + np.einsum("ij,kjl,l->ki", bR, R, tt_inv)
    out = np.empty((len(s), n))
    q_prev = np.radians(np.clip(q0, robot.lower_deg, robot.upper_deg))
    max_step = 0.0
    min_w = math.inf
    q_pred = q_prev
    for i in range(len(s)):
        oMdes = pin.SE3(np.ascontiguousarray(Rm[i]), pm[i])
        q, ok, J = _newton(robot, oMdes, q_pred, lo, hi, options.max_iter_warm, tol_p, tol_r,
                           options.damping, exact=False)
        if not ok and q_pred is not q_prev:
            q, ok, J = _newton(robot, oMdes, q_prev, lo, hi, options.max_iter_warm, tol_p, tol_r,
                               options.damping, exact=True)
        if not ok:
            return JointPath(False, np.degrees(out[:i]), s[:i], math.degrees(max_step),
                             min_w if i else 0.0,
                             f"unreachable at {100 * s[i]:.1f}% of the leg "
                             f"(x={P[i, 0]:.1f}, y={P[i, 1]:.1f}, z={P[i, 2]:.1f} mm)", float(s[i]), 604)
        step = float(np.max(np.abs(q - q_prev)))
        w = _yoshikawa(J)
        max_step = max(max_step, step)
        min_w = min(min_w, w)
        out[i] = q
        if step > jump:
            return JointPath(False, np.degrees(out[:i + 1]), s[:i + 1], math.degrees(max_step), min_w,
                             f"joint jump of {math.degrees(step):.1f} deg (> {options.max_joint_step_deg:g}) "
                             f"at {100 * s[i]:.1f}% of the leg", float(s[i]))
        if w < options.min_manipulability:
            return JointPath(False, np.degrees(out[:i + 1]), s[:i + 1], math.degrees(max_step), min_w,
                             f"near a singularity at {100 * s[i]:.1f}% of the leg (manipulability "
                             f"{w:.2e} < {options.min_manipulability:.0e})", float(s[i]))
        q_pred = np.minimum(np.maximum(2.0 * q - q_prev, lo), hi) if i else q
        q_prev = q
    return JointPath(True, np.degrees(out), s, math.degrees(max_step), min_w)
