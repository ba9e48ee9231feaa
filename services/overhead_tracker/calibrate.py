"""``studio calibrate overhead``: calibrate the overhead rig in the simulator with a chessboard
(paper Sec. III-A: the ceiling cameras "are calibrated with respect to a common world frame, with
individual intrinsic and extrinsic parameters"; issue 5 §3).

Procedure per camera, as in a real studio:

1. **Intrinsics** — a hand-held chessboard is shown at many poses (distances, tilts, all over the
   image). pybullet renders each view through the simulator's TRUE camera (robot_sim's renderer
   and camera truth); ``cv2.findChessboardCorners`` + ``cornerSubPix`` find the corners;
   ``cv2.calibrateCamera`` estimates K and the distortion.
2. **Extrinsics** — a large floor chessboard is laid at surveyed positions of the world frame
   (floor marks), once also on a 1 m table so the points are not coplanar; ``cv2.solvePnP`` on
   all placements' corners in world coordinates gives X_cam = R(rvec) X_world + tvec.

The estimates (never the truth) are written into the studio config's ``overhead.cameras``
(text edit of that block only, so comments and the rest of the file are kept; the result is
validated before it replaces the file). The report gives the reprojection errors and the error
against the simulator's true camera parameters. Bar: reprojection ≤ 0.5 px, camera position
error ≤ 2 cm.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from .camera_model import PinholeCamera, rotation_to_rvec

PATTERN = (9, 6)  # inner corners (columns, rows)
HAND_SQUARE_M = 0.15
FLOOR_SQUARE_M = 0.25
# surveyed floor placements of the floor board: centre (x, y, z) and yaw (rad)
FLOOR_PLACEMENTS = [((0.0, 0.0, 0.0), 0.0), ((-1.6, 0.9, 0.0), 0.3), ((1.6, 0.9, 0.0), -0.3),
                    ((0.0, -1.6, 0.0), 0.0), ((0.0, 1.8, 0.0), 0.1), ((0.2, 0.3, 1.0), 0.0)]


@dataclass(frozen=True)
class TrueCamera:
    """What the simulator renders with (truth; only used to render and to score)."""

    id: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    world_T_cam: np.ndarray  # 4×4, OpenCV optical frame


@dataclass
class CameraReport:
    id: str
    views_used: int
    views_shown: int
    reprojection_intrinsic_px: float
    reprojection_extrinsic_px: float
    fx: float
    fy: float
    cx: float
    cy: float
    dist: list[float]
    rvec: list[float]
    tvec: list[float]
    position_err_cm: float | None = None
    rotation_err_deg: float | None = None
    focal_err_pct: float | None = None
    principal_err_px: float | None = None


# ----------------------------------------------------------------------------- board geometry
def board_image(pattern=PATTERN, px_per_square: int = 64, border_squares: float = 0.75) -> np.ndarray:
    """RGB texture of a chessboard with ``pattern`` inner corners and a white border.

    The square just outside inner corner 0 (top-left) is black — used to fix the corner order.
    """
    cols, rows = pattern[0] + 1, pattern[1] + 1
    b = int(round(border_squares * px_per_square))
    img = np.full((rows * px_per_square + 2 * b, cols * px_per_square + 2 * b, 3), 255, np.uint8)
    for r in range(rows):
        for c in range(cols):
            if (r + c) % 2 == 0:
                y0, x0 = b + r * px_per_square, b + c * px_per_square
                img[y0:y0 + px_per_square, x0:x0 + px_per_square] = 0
    return img


def board_size_m(square_m: float, pattern=PATTERN, border_squares: float = 0.75) -> tuple[float, float]:
    return ((pattern[0] + 1 + 2 * border_squares) * square_m, (pattern[1] + 1 + 2 * border_squares) * square_m)


def board_points(square_m: float, pattern=PATTERN) -> np.ndarray:
    """Inner corners in the board frame (x right, y down the texture, z = 0), OpenCV order."""
    cols, rows = pattern
    xs = (np.arange(cols) - (cols - 1) / 2) * square_m
    ys = (np.arange(rows) - (rows - 1) / 2) * square_m
    g = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    return np.c_[g, np.zeros(len(g))].astype(np.float64)


def look_frame(z_axis, up_hint=(0.0, 0.0, 1.0)) -> np.ndarray:
    z = np.asarray(z_axis, float) / np.linalg.norm(z_axis)
    x = np.cross(np.asarray(up_hint, float), z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


# ----------------------------------------------------------------------------- corner detection
def detect(rgb: np.ndarray, pattern=PATTERN) -> np.ndarray | None:
    """Sub-pixel inner corners (N, 2) in OpenCV order with corner 0 next to the black corner square."""
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    ok, corners = cv2.findChessboardCorners(gray, pattern, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), crit).reshape(-1, 2)
    grid = corners.reshape(pattern[1], pattern[0], 2)
    # the square diagonally outside corner 0 must be black; else the detector ran the other way
    c0, c11 = grid[0, 0], grid[1, 1]
    probe = c0 + 0.5 * (c0 - c11)
    u, v = int(round(probe[0])), int(round(probe[1]))
    if not (0 <= u < gray.shape[1] and 0 <= v < gray.shape[0]):
        return None
    cn, cm = grid[-1, -1], grid[-2, -2]
    probe2 = cn + 0.5 * (cn - cm)
    u2, v2 = int(round(probe2[0])), int(round(probe2[1]))
    if not (0 <= u2 < gray.shape[1] and 0 <= v2 < gray.shape[0]):
        return None
    if gray[v, u] > gray[v2, u2]:
        corners = corners[::-1].copy()
    return corners


# ----------------------------------------------------------------------------- simulator scene
class BoardScene:
    """A pybullet client with one textured chessboard quad, rendered through robot_sim's camera."""

    def __init__(self, renderer: str = "auto"):
        import pybullet as p

        from robot_sim import render as rs_render
        from robot_sim.geometry import quad
        from robot_sim.world import Scene, image_file, mesh_file

        self.p, self.render_mod = p, rs_render
        self.client = p.connect(p.DIRECT)
        self.renderer = rs_render.load_renderer(self.client, renderer)
        self.scene = Scene(self.client)
        self.light = rs_render.Lighting()
        tex = image_file("calib_chessboard", board_image())
        self._bodies = {}
        for name, sq in (("hand", HAND_SQUARE_M), ("floor", FLOOR_SQUARE_M)):
            w, h = board_size_m(sq)
            shape = self.scene.shape("mesh", (w, h), mesh_path=mesh_file(f"calib_board_{name}", quad(w, h)))
            self._bodies[name] = self.scene.body(shape, (0, 0, -50), name=f"calib_{name}", texture=tex)
        # a grey floor far below, so the board is seen against a plain background
        self.scene.box((0, 0, -0.05), (10, 10, 0.04), (0.45, 0.45, 0.45))

    def close(self) -> None:
        self.p.disconnect(self.client)

    def place(self, name: str, world_T_board: np.ndarray | None) -> None:
        """Pose the board (board frame: x right, y down the texture, z into the board's back)."""
        body = self._bodies[name]
        if world_T_board is None:
            T = np.eye(4)
            T[:3, 3] = (0, 0, -50)
        else:
            # quad mesh: local x right, z up the texture, facing −y → map to the board frame
            quad_T_board = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]])
            T = world_T_board @ np.linalg.inv(quad_T_board)
        self.scene.move(body, T)

    def shoot(self, cam: TrueCamera) -> np.ndarray:
        K = self.render_mod.Intrinsics(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
        return self.render_mod.render(self.client, self.renderer, K, cam.world_T_cam, self.light).rgb


def hand_poses(cam: TrueCamera, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Board poses in front of the camera: spread over the image, 2–4 m away, tilted ≤ 40°."""
    out = []
    R_wc, c = cam.world_T_cam[:3, :3], cam.world_T_cam[:3, 3]
    for k in range(n):
        u = rng.uniform(0.2, 0.8) * cam.width
        v = rng.uniform(0.2, 0.8) * cam.height
        ray = R_wc @ np.array([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0])
        ray /= np.linalg.norm(ray)
        d = rng.uniform(2.0, 3.5)
        centre = c + d * ray
        # board normal (its +z, pointing away from the camera) tilted from the line of sight
        tilt = rng.uniform(0.15, 0.7) * np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a)])
        base = look_frame(ray, R_wc[:, 1] * -1.0)
        n_axis = base @ np.array([tilt[0], tilt[1], 1.0])
        R = look_frame(n_axis, -R_wc[:, 1])
        spin = rng.uniform(-0.4, 0.4)
        Rz = np.array([[np.cos(spin), -np.sin(spin), 0], [np.sin(spin), np.cos(spin), 0], [0, 0, 1]])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R @ Rz, centre
        out.append(T)
    return out


def floor_pose(centre, yaw: float) -> np.ndarray:
    """Floor board lying face up: board x along world (cos yaw, sin yaw), board z pointing down."""
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, s, 0], [s, -c, 0], [0, 0, -1.0]])  # columns: board x, y, z in the world
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, centre
    return T


# ----------------------------------------------------------------------------- calibration
def calibrate_camera(scene: BoardScene, cam: TrueCamera, views: int, rng: np.random.Generator,
                     fix_k3: bool = True) -> tuple[PinholeCamera, CameraReport]:
    obj_hand, obj_floor = board_points(HAND_SQUARE_M), board_points(FLOOR_SQUARE_M)
    objs, imgs = [], []
    scene.place("floor", None)
    for T in hand_poses(cam, views, rng):
        scene.place("hand", T)
        corners = detect(scene.shoot(cam))
        if corners is not None:
            objs.append(obj_hand.astype(np.float32))
            imgs.append(corners.astype(np.float32))
    scene.place("hand", None)
    world_pts, floor_img = [], []
    for centre, yaw in FLOOR_PLACEMENTS:
        Tb = floor_pose(centre, yaw)
        scene.place("floor", Tb)
        corners = detect(scene.shoot(cam))
        if corners is None:
            continue
        objs.append(obj_floor.astype(np.float32))  # also a view for the intrinsics
        imgs.append(corners.astype(np.float32))
        world_pts.append(obj_floor @ Tb[:3, :3].T + Tb[:3, 3])
        floor_img.append(corners)
    scene.place("floor", None)
    if len(objs) < 6:
        raise RuntimeError(f"camera {cam.id}: only {len(objs)} chessboard views detected, need ≥ 6")
    if len(world_pts) < 1:
        raise RuntimeError(f"camera {cam.id}: the floor chessboard was not detected at any placement")
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    # OpenCV's own homography-based initialisation; no prior on K
    rms, K, dist, _, _ = cv2.calibrateCamera(objs, imgs, (cam.width, cam.height), None, None, flags=flags)
    W = np.concatenate(world_pts).astype(np.float64)
    P = np.concatenate(floor_img).astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(W, P, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise RuntimeError(f"camera {cam.id}: solvePnP failed")
    rvec, tvec = cv2.solvePnPRefineLM(W, P, K, dist, rvec, tvec)
    proj, _ = cv2.projectPoints(W, rvec, tvec, K, dist)
    ext_rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - P) ** 2, axis=1))))
    est = PinholeCamera(id=cam.id, width=cam.width, height=cam.height, fx=float(K[0, 0]), fy=float(K[1, 1]),
                        cx=float(K[0, 2]), cy=float(K[1, 2]), rvec=tuple(float(v) for v in rvec.ravel()),
                        tvec=tuple(float(v) for v in tvec.ravel()), dist=tuple(float(v) for v in dist.ravel()[:5]))
    rep = CameraReport(id=cam.id, views_used=len(objs), views_shown=views + len(FLOOR_PLACEMENTS),
                       reprojection_intrinsic_px=float(rms), reprojection_extrinsic_px=ext_rms,
                       fx=est.fx, fy=est.fy, cx=est.cx, cy=est.cy, dist=list(est.dist),
                       rvec=list(est.rvec), tvec=list(est.tvec))
    score(rep, est, cam)
    return est, rep


def score(rep: CameraReport, est: PinholeCamera, truth: TrueCamera) -> None:
    """Fill the errors against the simulator's true camera."""
    true_R = truth.world_T_cam[:3, :3].T
    rep.position_err_cm = float(np.linalg.norm(est.position - truth.world_T_cam[:3, 3]) * 100)
    dR = est.R @ true_R.T
    rep.rotation_err_deg = float(np.degrees(np.linalg.norm(rotation_to_rvec(dR))))
    rep.focal_err_pct = float(max(abs(est.fx / truth.fx - 1), abs(est.fy / truth.fy - 1)) * 100)
    rep.principal_err_px = float(math.hypot(est.cx - truth.cx, est.cy - truth.cy))


# ----------------------------------------------------------------------------- config writing
def _fmt(v: float, nd: int) -> str:
    s = f"{v:.{nd}f}".rstrip("0").rstrip(".")
    return "0.0" if s in ("-0", "0", "") else s


def camera_yaml(cam: PinholeCamera, fps: float | None, indent: str) -> str:
    d = ", ".join(_fmt(v, 6) for v in cam.dist)
    extra = f", fps: {_fmt(fps, 3)}" if fps is not None else ""
    return (f"{indent}- {{id: {cam.id}, width: {cam.width}, height: {cam.height}, fx: {_fmt(cam.fx, 3)}, "
            f"fy: {_fmt(cam.fy, 3)}, cx: {_fmt(cam.cx, 3)}, cy: {_fmt(cam.cy, 3)}{extra},\n"
            f"{indent}   dist: [{d}],\n"
            f"{indent}   rvec: [{', '.join(_fmt(v, 6) for v in cam.rvec)}], "
            f"tvec: [{', '.join(_fmt(v, 6) for v in cam.tvec)}]}}\n")


def replace_overhead_cameras(text: str, cams: list[PinholeCamera], fps: dict[str, float] | None = None) -> str:
    """The YAML text with only the ``overhead: cameras:`` block replaced (comments elsewhere kept)."""
    lines = text.splitlines(keepends=True)
    start = next((i for i, ln in enumerate(lines) if ln.rstrip() == "overhead:" or ln.startswith("overhead:")), None)
    if start is None:
        raise ValueError("the studio config has no top-level 'overhead:' section to write the calibration into")
    end = next((i for i in range(start + 1, len(lines))
                if lines[i].strip() and not lines[i][0].isspace() and not lines[i].lstrip().startswith("#")), len(lines))
    cam_i = next((i for i in range(start + 1, end) if lines[i].strip().startswith("cameras:")), None)
    if cam_i is None:
        raise ValueError("overhead: has no 'cameras:' key to replace")
    ind = len(lines[cam_i]) - len(lines[cam_i].lstrip())
    stop = end
    for i in range(cam_i + 1, end):
        s = lines[i]
        if not s.strip():
            continue
        if len(s) - len(s.lstrip()) <= ind and not s.lstrip().startswith("-"):
            stop = i
            break
    while stop > cam_i + 1 and not lines[stop - 1].strip():
        stop -= 1  # keep blank lines after the block
    item_indent = " " * (ind + 2)
    block = [" " * ind + "cameras:\n"] + [camera_yaml(c, (fps or {}).get(c.id), item_indent) for c in cams]
    return "".join(lines[:cam_i]) + "".join(block) + "".join(lines[stop:])


def write_config(src: Path, out: Path, cams: list[PinholeCamera]) -> None:
    from middleware.config import StudioConfig, validate
    import yaml

    text = src.read_text()
    old = validate(StudioConfig, yaml.safe_load(text), str(src))
    fps = {c.id: c.fps for c in old.overhead.cameras}
    new_text = replace_overhead_cameras(text, cams, fps)
    validate(StudioConfig, yaml.safe_load(new_text), f"{out} (calibrated)")
    tmp = out.with_name(out.name + f".{os.getpid()}.tmp")
    tmp.write_text(new_text)
    os.replace(tmp, out)


# ----------------------------------------------------------------------------- truth and CLI
def sim_true_cameras(studio) -> list[TrueCamera]:
    """The simulator's true overhead cameras (``robot_sim.rig``) for the studio's overhead ids.

    Used only to render the chessboard views and to score the result, never written anywhere.
    """
    from robot_sim.rig import true_overhead

    out = []
    for cam in studio.overhead.cameras:
        c = true_overhead(cam.id)
        out.append(TrueCamera(id=c.id, width=c.width, height=c.height, fx=c.fx, fy=c.fy, cx=c.cx, cy=c.cy,
                              world_T_cam=c.T_world_cam))
    return out


def run(truth: list[TrueCamera], views: int = 14, seed: int = 0, renderer: str = "auto"):
    rng = np.random.default_rng(seed)
    scene = BoardScene(renderer)
    try:
        results = [calibrate_camera(scene, cam, views, rng) for cam in truth]
    finally:
        scene.close()
    return [r[0] for r in results], [r[1] for r in results], scene.renderer


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "overhead":
        argv = argv[1:]
    ap = argparse.ArgumentParser(prog="studio calibrate overhead", description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=None, help="studio config to read (default deploy/studio.yaml)")
    ap.add_argument("--out", default=None, help="where to write the calibrated config (default: --config in place)")
    ap.add_argument("--views", type=int, default=14, help="hand-held chessboard views per camera")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--renderer", choices=["auto", "egl", "tiny"], default="auto")
    ap.add_argument("--json", default=None, help="also write the report as JSON here")
    ap.add_argument("--dry-run", action="store_true", help="report only, write no config")
    a = ap.parse_args(argv)
    from middleware.config import DEFAULT_STUDIO, ConfigError, load_studio

    src = Path(a.config) if a.config else DEFAULT_STUDIO
    try:
        studio = load_studio(src)
    except ConfigError as exc:
        print(f"calibrate: {exc}", file=sys.stderr)
        return 2
    truth = sim_true_cameras(studio)
    cams, reports, renderer = run(truth, a.views, a.seed, a.renderer)
    print(f"overhead calibration ({renderer} renderer, pattern {PATTERN[0]}x{PATTERN[1]}):")
    print(f"{'camera':16s} {'views':>5s} {'reproj_px':>9s} {'pnp_px':>7s} {'pos_err_cm':>10s} "
          f"{'rot_err_deg':>11s} {'f_err_pct':>9s} {'c_err_px':>8s}")
    for r in reports:
        print(f"{r.id:16s} {r.views_used:5d} {r.reprojection_intrinsic_px:9.3f} {r.reprojection_extrinsic_px:7.3f} "
              f"{r.position_err_cm:10.2f} {r.rotation_err_deg:11.3f} {r.focal_err_pct:9.3f} {r.principal_err_px:8.2f}")
    ok = all(r.reprojection_intrinsic_px <= 0.5 and r.reprojection_extrinsic_px <= 0.5 and r.position_err_cm <= 2.0
             for r in reports)
    print("bar (reprojection ≤ 0.5 px, position error ≤ 2 cm):", "met" if ok else "NOT met")
    if a.json:
        Path(a.json).write_text(json.dumps({"renderer": renderer, "cameras": [asdict(r) for r in reports]}, indent=2))
    if not a.dry_run:
        out = Path(a.out) if a.out else src
        write_config(src, out, cams)
        print(f"wrote calibrated overhead.cameras into {out}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
