"""Projection of a 3D point into a posed, zoomed robot camera, checked
against the simulator: pybullet renders a small marker at a known world point through the
RX-160L's camera (pose from forward kinematics, zoom as hfov) and the marker's centroid must land
where ``services.handover.projection`` puts it."""
import math

import numpy as np
import pytest

from services.handover import projection as pj

W, H = 320, 240


def _pose_look_at(cam, target, roll=0.0):
    """world_T_optical of a camera at ``cam`` looking at ``target`` (OpenCV axes), rolled by ``roll``."""
    c, t = np.asarray(cam, float), np.asarray(target, float)
    z = (t - c) / np.linalg.norm(t - c)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)
    cr, sr = math.cos(roll), math.sin(roll)
    R = R @ np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, c
    return T


def test_intrinsics_follow_the_zoom_convention():
    fx, fy, cx, cy = pj.intrinsics(60.0, 640, 480)
    assert fx == fy == pytest.approx(320 / math.tan(math.radians(30)))
    assert (cx, cy) == (320.0, 240.0)
    with pytest.raises(ValueError):
        pj.intrinsics(0.0, 640, 480)


def test_point_on_the_axis_projects_to_the_centre_and_zoom_scales_offsets():
    T = _pose_look_at((0, -3, 1.5), (0, 0, 1.5))
    u, v, d = pj.project_point(T, 40.0, W, H, (0, 0, 1.5))
    assert (u, v, d) == pytest.approx((W / 2, H / 2, 3.0))
    off = (0.3, 0, 1.7)  # right of and above the axis
    u1, v1, _ = pj.project_point(T, 40.0, W, H, off)
    u2, v2, _ = pj.project_point(T, 20.0, W, H, off)
    assert u1 > W / 2 and v1 < H / 2
    ratio = math.tan(math.radians(20)) / math.tan(math.radians(10))
    assert (u2 - W / 2) == pytest.approx((u1 - W / 2) * ratio)
    assert (v2 - H / 2) == pytest.approx((v1 - H / 2) * ratio)
    _, _, d_behind = pj.project_point(T, 40.0, W, H, (0, -5, 1.5))
    assert d_behind < 0 and not pj.point_in_view(W / 2, H / 2, d_behind, W, H)


def test_presenter_omega_pose_height_angle_and_view():
    T = _pose_look_at((0, -4, 1.6), (0, 0, 1.6))
    om = pj.project_presenter(T, 30.0, W, H, (0, 0, 0), height_m=1.8, neck_fraction=0.8)
    f = pj.intrinsics(30.0, W, H)[0]
    # neck 0.16 m below the axis at 4 m, head top 0.2 m above it: h = f·0.36/4
    assert om.y == pytest.approx(H / 2 + f * 0.16 / 4, abs=1e-6)
    assert om.h == pytest.approx(f * 0.36 / 4, rel=1e-6)
    assert om.theta == pytest.approx(0.0, abs=1e-9) and om.in_view
    rolled = pj.project_presenter(_pose_look_at((0, -4, 1.6), (0, 0, 1.6), roll=0.2), 30.0, W, H, (0, 0, 0),
                                  height_m=1.8, neck_fraction=0.8)
    assert rolled.theta == pytest.approx(-0.2, abs=1e-6)  # camera rolled +0.2 → shoulders turn −0.2
    assert rolled.h == pytest.approx(om.h, rel=1e-6)
    away = pj.project_presenter(T, 30.0, W, H, (3.0, 0, 0))
    assert not away.in_view


@pytest.fixture(scope="module")
def bullet():
    p = pytest.importorskip("pybullet")
    render = pytest.importorskip("robot_sim.render")
    cid = p.connect(p.DIRECT)
    try:
        renderer = render.load_renderer(cid, "auto")
        yield p, cid, renderer, render
    finally:
        p.disconnect(cid)


@pytest.mark.parametrize("q_deg,hfov,point", [
    ([0, 0, 90, -90, 0, 0], 40.0, (-0.8, 0.8, 1.4)),
    ([20, -10, 95, -85, 15, 8], 25.0, None),
    ([-15, 5, 80, -90, -10, -5], 12.0, None),
])
def test_marker_projection_matches_the_simulator(bullet, q_deg, hfov, point):
    from middleware.config import load_studio
    from robot_models import kinematics as kin
    from robot_sim.geometry import base_transform

    p, cid, renderer, render = bullet
    studio = load_studio()
    robot = studio.robot("rx160l")
    m = kin.model(robot.model)
    T = base_transform(robot.base.xyz, robot.base.yaw_deg) @ kin.fk(m, np.radians(q_deg))["camera_optical"]
    if point is None:  # a point 5 m down the lens axis, shifted towards an image corner
        point = T[:3, 3] + 5.0 * T[:3, 2] + 0.25 * math.tan(math.radians(hfov / 2)) * 5.0 * (T[:3, 0] - 0.6137 * T[:3, 1]) * 1.0913
    radius = 0.004 * 5.0 * math.tan(math.radians(hfov / 2)) * 4  # a few pixels wide
    vs = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=[1, 0, 0, 1], physicsClientId=cid)
    body = p.createMultiBody(baseMass=0, baseVisualShapeIndex=vs, basePosition=list(point), physicsClientId=cid)
    try:
        K = render.Intrinsics.from_hfov(hfov, W, H)
        res = render.render(cid, renderer, K, T, render.Lighting())
        mask = res.seg == body
        assert mask.sum() >= 4, "marker not rendered"
        vv, uu = np.nonzero(mask)
        u, v, d = pj.project_point(T, hfov, W, H, point)
        assert pj.point_in_view(u, v, d, W, H)
        err = math.hypot(uu.mean() - u, vv.mean() - v)
        assert err < 0.5
    finally:
        p.removeBody(body, physicsClientId=cid)


def test_rays_meet_where_two_cameras_see_the_same_point_and_not_when_parallel_or_behind():
    from services.handover.logic import pose7_matrix
    from tests.test_handover_service import _look_at_pose7

    pixel_ray, rays_meet, project_point = pj.pixel_ray, pj.rays_meet, pj.project_point

    target = np.array([0.3, 0.2, 1.45])
    rays = []
    for cam in ((0.0, -4.0, 1.6), (4.5, 0.2, 1.6)):
        T = pose7_matrix(_look_at_pose7(cam, target))
        u, v, _ = project_point(T, 40.0, 640, 480, target)
        rays.append(pixel_ray(T, 40.0, 640, 480, u, v))
    point, gap = rays_meet(*rays)
    assert point == pytest.approx(target, abs=1e-6) and gap == pytest.approx(0.0, abs=1e-6)
    c, d = rays[0]
    assert rays_meet((c, d), (c + np.array([0.5, 0.0, 0.0]), d)) is None  # parallel: no depth
    assert rays_meet(rays[0], (rays[1][0], -rays[1][1])) is None  # behind the second camera
    skew = (np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    assert rays_meet(skew, (np.array([2.0, -1.0, 0.3]), np.array([0.0, 1.0, 0.0])))[1] == pytest.approx(0.3)
