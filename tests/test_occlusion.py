"""Line of sight through the surveyed set (services/handover/occlusion.py): each shape hides what it
should and nothing behind or beside it; a bad set piece names what is missing; and against the
simulator — the estimate from the camera pose, the presenter's position and the set survey agrees
with the rendered visible fraction as the presenter walks behind partial_occlusion's flat."""
from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from services.handover.occlusion import SAMPLES, SetPiece, line_of_sight, silhouette_points

CAM = (0.0, -4.0, 1.6)
HERE = (0.0, 0.0, 0.0)  # the presenter stands at the origin, facing the camera


def _flat(x0, x1, y=-2.0, top=2.2, yaw=0.0):
    return SetPiece(name="flat", shape="box", centre=((x0 + x1) / 2, y, 0.0), size=(x1 - x0, 0.06, top), yaw_deg=yaw)


def test_nothing_in_the_way_sees_everything():
    assert line_of_sight(CAM, HERE, 1.78, []).visible == 1.0
    s = line_of_sight(CAM, HERE, 1.78, [_flat(1.0, 2.0), _flat(-1, 1, y=1.0)])  # beside, and behind him
    assert s.visible == 1.0 and s.blocked_by == ""


def test_a_flat_between_hides_him_and_half_a_flat_hides_half():
    full = line_of_sight(CAM, HERE, 1.78, [_flat(-0.5, 0.5)])
    assert full.visible == 0.0 and full.blocked_by == "flat"
    half = line_of_sight(CAM, HERE, 1.78, [_flat(0.0, 0.5)])  # its edge on his body axis
    assert 0.35 <= half.visible <= 0.65
    low = line_of_sight(CAM, HERE, 1.78, [_flat(-0.5, 0.5, top=1.0)])  # a desk-high piece: below the chest
    assert low.visible == 1.0


def test_the_yaw_turns_a_flat_about_its_centre():
    # 1 m wide from his body axis to the right: face-on it hides his right half; turned 90° about
    # its centre it stands edge-on half a metre to the right of every ray
    face_on = line_of_sight(CAM, HERE, 1.78, [_flat(0.0, 1.0)])
    edge_on = line_of_sight(CAM, HERE, 1.78, [_flat(0.0, 1.0, yaw=90.0)])
    assert 0.35 <= face_on.visible <= 0.65 and edge_on.visible == 1.0


def test_cylinders_and_spheres():
    column = SetPiece(shape="cylinder", centre=(0.0, -2.0, 0.0), radius=0.3, height=3.0)
    assert line_of_sight(CAM, HERE, 1.78, [column]).visible < 0.4
    stump = SetPiece(shape="cylinder", centre=(0.0, -2.0, 0.0), radius=0.3, height=0.8)
    assert line_of_sight(CAM, HERE, 1.78, [stump]).visible == 1.0
    ball = SetPiece(shape="sphere", centre=(0.0, -2.0, 1.6), radius=0.4)
    assert line_of_sight(CAM, HERE, 1.78, [ball]).visible < 0.3
    aside = SetPiece(shape="sphere", centre=(1.5, -2.0, 1.6), radius=0.4)
    assert line_of_sight(CAM, HERE, 1.78, [aside]).visible == 1.0


def test_silhouette_is_square_to_the_line_of_sight_and_scales_with_height():
    pts = silhouette_points(CAM, HERE, 1.78)
    assert pts.shape == (SAMPLES, 3)
    assert np.allclose(pts[:, 1], 0.0)  # camera straight in front: the patch lies in the x–z plane
    assert pts[:, 2].max() <= 1.78 and pts[:, 2].min() >= 0.818 * 1.78 - 0.16 - 1e-9
    tall = silhouette_points(CAM, HERE, 2.0)
    assert np.ptp(tall[:, 0]) > np.ptp(pts[:, 0])


@pytest.mark.parametrize("bad, what", [
    ({"shape": "box", "centre": (0, 0, 0)}, "size"),
    ({"shape": "cylinder", "centre": (0, 0, 0), "radius": 0.2}, "height"),
    ({"shape": "sphere", "centre": (0, 0, 0)}, "radius"),
    ({"shape": "cone", "centre": (0, 0, 0)}, "shape"),
])
def test_bad_set_piece_names_what_is_wrong(bad, what):
    with pytest.raises(ValidationError, match=what):
        SetPiece(**bad)


def test_estimate_agrees_with_the_rendered_visible_fraction():
    """partial_occlusion in the simulator: the robots follow the presenter as he walks behind the
    flat; at each probe time the estimate from the robot's camera pose, the true floor position and
    the set survey is within 0.2 of the truth's visible fraction (which also counts his own arms)."""
    from bench.harness import scenario_survey
    from robot_sim.studio import Studio

    pieces = [SetPiece(**p) for p in scenario_survey("partial_occlusion")]
    studio = Studio("auto")
    try:
        studio.load("partial_occlusion")
        probes = (0.5, 2.8, 4.4, 5.5, 6.6, 8.0, 9.0)  # in the open, entering, behind the flat, out again
        seen = []
        for t in probes:
            while studio.sim_time + 1e-9 < t:
                studio.step(0.004)
            pres = studio.truth_presenter()
            for cam, robot in (("cam1", "rx160l"), ("cam2", "rx90")):
                truth = studio.truth(cam).visible_fraction
                est = line_of_sight(studio.robot_state(robot).camera_pose[:3], (pres.x, pres.y, pres.z),
                                    pres.height_m, pieces).visible
                seen.append((t, cam, round(truth, 2), round(est, 2)))
    finally:
        studio.close()
    assert all(abs(tr - est) <= 0.2 for _, _, tr, est in seen), seen
    # the probes cover both sides of the question
    assert any(tr < 0.3 for _, _, tr, _ in seen) and any(tr > 0.9 for _, _, tr, _ in seen), seen
