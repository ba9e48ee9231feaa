"""Recall part of ``studio bench shot_recall``: return to a taught shot with a perturbed robot.

The world: the studio robot model (``robot_models.kinematics``, RX160L from its URDF) looks at a
planar set detail (a scikit-image photograph on a 1.6 m board, 3 m away, facing the camera). The
shot is taught on the robot as modelled: reference image, a 200×200 template, joints, zoom,
the board's depth. At recall the robot differs from the model the controller is told: joint zero
offsets ±0.3°, link lengths ±3 mm, the camera mount ±0.5° (a re-homed robot, a remounted camera, a
replacement unit). It starts from a random pose displaced up to 0.5 m / 20° and with the zoom off
by up to 10 %; the recall drives the stored joints and zoom (kinematic return), then servos on
ESM (``services.shots.recall``) until converged.

The camera image is the exact plane-induced homography of the board from the robot's TRUE camera
pose (K [r1 r2 t]), plus sensor noise — a planar detail's image is exactly this warp. The
``esm_pybullet`` row renders the same board as a textured quad in pybullet (the studio's renderer)
instead (``--pybullet-trials``, its own count: it renders a few frames a second). Time is modelled: each
servo step costs one frame period plus the joint move at the model's speed and acceleration
limits (trapezoid per joint, the slowest joint decides), plus the step's measured CPU time
(alignment, decomposition, joints). Reported against the truth: the final
camera pose error (mm, degrees) against the taught pose, the image error (px RMS over the
template), the time from the end of the kinematic return to convergence, and the success rate.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import cv2
import numpy as np

from robot_models import kinematics as kin

COLUMNS = ["method", "scenario_set", "trials", "success_rate", "success_ci95_low", "kinematic_err_mm_median",
           "kinematic_err_deg_median", "pose_err_mm_median", "pose_err_deg_median", "pose_err_mm_p95",
           "image_err_px_rms_median", "converge_s_median", "converge_s_p95", "steps_median", "ms_per_alignment"]

WIDTH, HEIGHT = 640, 360
HFOV_DEG = 40.0
BOARD_M = 1.6
DEPTH_M = 3.0
FRAME_S = 1.0 / 25.0
NOISE_GREY = 1.0
# The taught shot: home with the wrist turned 30 degrees (home itself is a wrist singularity,
# where a millimetre camera move needs large wrist swings).
SHOT_OFFSET_DEG = [0.0, 0.0, 0.0, 0.0, 30.0, 0.0]
# The template: most of the board (a wider template sees more perspective, which is what tells
# a sideways move from a rotation).
TEMPLATE_WH = (400, 300)
# Reporting trials start here: away from the tuning seeds and from the handful of seeds the
# servo gain and the template size were chosen on during development (0-4).
REPORTING_SEED = 500_000
# Where the presenter stands in the image when a trial has one (x, y, w, h px).
PRESENTER_BOX = (300, 60, 70, 300)
PERTURB = {"joint_offset_deg": 0.3, "link_mm": 3.0, "mount_deg": 0.5}
START = {"shift_m": 0.5, "rot_deg": 20.0, "zoom": 0.10}


def _rot(axis: np.ndarray, ang: float) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = cv2.Rodrigues(np.asarray(axis, float) * ang)[0]
    return M


def perturbed(m: kin.RobotModel, rng: np.random.Generator) -> kin.RobotModel:
    """The model with joint zero offsets, link length errors and a camera mount error."""
    chain = []
    for j in m.chain:
        o = j.origin.copy()
        L = np.linalg.norm(o[:3, 3])
        if L > 1e-6:
            o[:3, 3] *= 1.0 + rng.uniform(-1, 1) * PERTURB["link_mm"] / 1000.0 / L
        if j.revolute:
            o = o @ _rot(j.axis, np.radians(rng.uniform(-1, 1) * PERTURB["joint_offset_deg"]))
        if j.child == "camera_optical":
            ax = rng.normal(size=3)
            o = o @ _rot(ax / np.linalg.norm(ax), np.radians(rng.uniform(-1, 1) * PERTURB["mount_deg"]))
        chain.append(replace(j, origin=o))
    return replace(m, chain=tuple(chain))


class Board:
    """A photograph on a plane facing the taught camera at ``DEPTH_M``."""

    def __init__(self, texture: np.ndarray, T_ref: np.ndarray):
        self.tex = texture
        h, w = texture.shape
        self.S = np.array([[BOARD_M / w, 0.0, -BOARD_M / 2], [0.0, BOARD_M / h, -BOARD_M / 2], [0.0, 0.0, 1.0]])
        R, c = T_ref[:3, :3], T_ref[:3, 3]
        self.origin = c + R[:, 2] * DEPTH_M          # board centre on the optical axis
        self.e1, self.e2 = R[:, 0], R[:, 1]          # board axes along the image's x and y

    def render(self, T_cam: np.ndarray, hfov_deg: float, rng: np.random.Generator | None) -> np.ndarray:
        from services.shots.servo import intrinsics

        K = intrinsics(WIDTH, HEIGHT, hfov_deg)
        Rcw = T_cam[:3, :3].T
        tcw = -Rcw @ T_cam[:3, 3]
        P = np.stack([Rcw @ self.e1, Rcw @ self.e2, Rcw @ self.origin + tcw], axis=1)
        H = K @ P @ self.S
        img = cv2.warpPerspective(self.tex, H, (WIDTH, HEIGHT), flags=cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=90.0)
        if rng is not None:
            img = img + rng.normal(0.0, NOISE_GREY, img.shape).astype(np.float32)
        return img


def _quad_file() -> str:
    """A BOARD_M square with the whole texture on it (u along x, v along y), seen from -z on both
    sides; a pybullet box maps its texture per face in a layout that shows only part of it."""
    from robot_sim.world import mesh_file

    h = BOARD_M / 2
    v = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    idx = np.array([[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]])
    n = np.tile([0.0, 0.0, -1.0], (4, 1))
    return mesh_file("shot_board_quad", (v, idx, uv, n))


class PyBulletBoard:
    """The same board as a textured quad in a pybullet scene, rendered by the studio's renderer
    (``robot_sim.render``: EGL when it loads, else TinyRenderer)."""

    def __init__(self, client: int, scene, renderer: str, texture_file: str, T_ref: np.ndarray):
        import pybullet as p

        from robot_sim.geometry import quat_from_matrix

        self.client, self.renderer = client, renderer
        T = T_ref.copy()
        T[:3, 3] = T_ref[:3, 3] + T_ref[:3, 2] * DEPTH_M
        self.body = scene.body(scene.shape("mesh", (), mesh_path=_quad_file()), T[:3, 3], texture=texture_file,
                               orn=quat_from_matrix(T))

    def remove(self) -> None:
        import pybullet as p

        p.removeBody(self.body, physicsClientId=self.client)

    def render(self, T_cam: np.ndarray, hfov_deg: float, rng: np.random.Generator | None) -> np.ndarray:
        from robot_sim import render as R

        rgb = R.render(self.client, self.renderer, R.Intrinsics.from_hfov(hfov_deg, WIDTH, HEIGHT), T_cam,
                       R.Lighting()).rgb
        img = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
        if rng is not None:
            img = img + rng.normal(0.0, NOISE_GREY, img.shape).astype(np.float32)
        return img


def _move_time(m: kin.RobotModel, dq: np.ndarray) -> float:
    """Trapezoid time of the slowest joint at the model's speed and acceleration limits."""
    d = np.abs(dq)
    v, a = m.max_speed, m.max_accel
    t = np.where(d < v * v / a, 2.0 * np.sqrt(d / a), d / v + v / a)
    return float(np.max(t))


def _pose_err(T: np.ndarray, T_ref: np.ndarray) -> tuple[float, float]:
    dp = np.linalg.norm(T[:3, 3] - T_ref[:3, 3]) * 1000.0
    dR = T_ref[:3, :3].T @ T[:3, :3]
    return float(dp), float(np.degrees(np.linalg.norm(cv2.Rodrigues(dR)[0])))


def trial(rng: np.random.Generator, texture: np.ndarray, nominal: kin.RobotModel,
          presenter: bool = False, board_of=None) -> dict:
    """One recall; ``presenter`` stands a dark figure in front of the board, which the person
    tracker's box (here its true box, grown by a margin) masks out of the template."""
    from services.shots.recall import RecallParams, ShotRecall

    truth = perturbed(nominal, rng)
    q_ref = nominal.home_q + np.radians(SHOT_OFFSET_DEG)
    T_ref = kin.fk_camera(nominal, q_ref[None])[0]        # taught on the robot as modelled
    board = Board(texture, T_ref) if board_of is None else board_of(T_ref)
    ref_img = board.render(T_ref, HFOV_DEG, rng)
    tw, th = TEMPLATE_WH
    region = ((WIDTH - tw) // 2, (HEIGHT - th) // 2, tw, th)
    depth_stored = DEPTH_M * (1.0 + rng.uniform(-0.05, 0.05))   # the operator's estimate
    rec = ShotRecall(ref_img, region, q_ref, HFOV_DEG, depth_stored, nominal, RecallParams())
    # A random start: the camera displaced (IK of the nominal model), the zoom off.
    shift = rng.normal(size=3)
    shift *= rng.uniform(0, START["shift_m"]) / np.linalg.norm(shift)
    ax = rng.normal(size=3)
    T_start = T_ref.copy()
    T_start[:3, 3] += shift
    T_start[:3, :3] = cv2.Rodrigues(ax / np.linalg.norm(ax) * np.radians(rng.uniform(0, START["rot_deg"])))[0] @ T_ref[:3, :3]
    q_start = kin.ik_camera(nominal, T_start, q_ref).q
    q, zoom = rec.start()
    t_kin = _move_time(nominal, q - q_start)
    T_kin = kin.fk_camera(truth, q[None])[0]
    kin_mm, kin_deg = _pose_err(T_kin, T_ref)
    t, steps, ms = 0.0, 0, []
    out = None
    while True:
        T_true = kin.fk_camera(truth, q[None])[0]
        img = board.render(T_true, zoom, rng)
        box = None
        if presenter:
            box = PRESENTER_BOX
            x, y, w, h = box
            img[y:y + h, x:x + w] = 25.0
            box = (x - 8, y - 8, w + 16, h + 16)
        t0 = time.process_time()
        s = rec.step(img, q, zoom, presenter_box=box)
        ms.append((time.process_time() - t0) * 1000.0)
        t += FRAME_S + ms[-1] / 1000.0
        if s.converged or s.failed:
            out = s
            break
        t += _move_time(nominal, s.q_target - q)
        q = s.q_target
        steps += 1
    T_final = kin.fk_camera(truth, q[None])[0]
    mm, deg = _pose_err(T_final, T_ref)
    if board_of is not None:
        board.remove()
    # Image error against the truth: the final image vs the taught one over the template (px RMS).
    return {"converged": bool(out.converged), "pose_err_mm": mm, "pose_err_deg": deg, "kin_mm": kin_mm,
            "kin_deg": kin_deg, "image_err_px": out.image_err_px, "converge_s": t, "steps": steps,
            "kin_move_s": t_kin, "ms": float(np.median(ms)), "reason": out.reason}


def run(args) -> list[dict]:
    from bench.shot_recall import TUNING_SEED
    from services.shots.synthetic import PHOTOS, photo

    nominal = kin.model("RX160L")
    n = 4 if args.quick else args.trials
    seed0 = TUNING_SEED if args.set == "tuning" else REPORTING_SEED
    rows = []
    for presenter in (False, True):
        res = []
        for i in range(n):
            rng = np.random.default_rng(seed0 + 104729 * i + (7 if presenter else 0))
            res.append(trial(rng, photo(PHOTOS[i % 4]), nominal, presenter=presenter))
        rows.append(_row(res, args.set, "esm_presenter_masked" if presenter else "esm"))
    if args.pybullet_trials > 0:
        rows.append(_pybullet_row(4 if args.quick else args.pybullet_trials, seed0, nominal, args.set))
    return rows


def _pybullet_row(n: int, seed0: int, nominal: kin.RobotModel, set_name: str) -> dict:
    """Trials with the board rendered by pybullet (their own seeds and count: it renders a few frames a second)."""
    import pybullet as p
    from skimage import data

    from robot_sim import render as R
    from robot_sim.world import Scene, image_file
    from services.shots.synthetic import PHOTOS

    client = p.connect(p.DIRECT)
    try:
        scene, renderer = Scene(client), R.load_renderer(client)
        res = []
        for i in range(n):
            name = PHOTOS[i % 4]
            img = getattr(data, name)()
            img = np.stack([img] * 3, -1) if img.ndim == 2 else img
            tex = image_file(f"shot_board_{name}", np.ascontiguousarray(img))
            rng = np.random.default_rng(seed0 + 104729 * i + 13)
            res.append(trial(rng, None, nominal, board_of=lambda T: PyBulletBoard(client, scene, renderer, tex, T)))
    finally:
        p.disconnect(client)
    row = _row(res, set_name, "esm_pybullet")
    row["renderer"] = f"pybullet {renderer}"
    return row


def _row(res: list[dict], set_name: str, method: str) -> dict:
    from bench.common import wilson

    n = len(res)
    ok = [r for r in res if r["converged"]]
    k = len(ok)
    lo, hi = wilson(k, n)

    def med(key, rows=res, q=50):
        v = [r[key] for r in rows if r[key] is not None and not math.isnan(r[key])]
        return float(np.percentile(v, q)) if v else None

    return {
        "part": "recall", "method": method, "scenario_set": set_name, "perturbed": True, "trials": n,
        "converged": k, "success_rate": k / n, "success_ci95_low": lo, "success_ci95_high": hi,
        "kinematic_err_mm_median": med("kin_mm"), "kinematic_err_deg_median": med("kin_deg"),
        "pose_err_mm_median": med("pose_err_mm", ok), "pose_err_deg_median": med("pose_err_deg", ok),
        "pose_err_mm_p95": med("pose_err_mm", ok, 95), "pose_err_deg_p95": med("pose_err_deg", ok, 95),
        "image_err_px_rms_median": med("image_err_px", ok), "converge_s_median": med("converge_s", ok),
        "converge_s_p95": med("converge_s", ok, 95), "converged_within_2s": sum(r["converge_s"] <= 2.0 for r in ok),
        "steps_median": med("steps", ok), "ms_per_alignment": med("ms"),
        "renderer": "plane homography (no pybullet)", "failures": [r["reason"] for r in res if not r["converged"]],
    }
