"""The head-identity test (services/person_tracker/identity.py) on synthetic heads: a face whose
hair is on one side, and the look-alike's — the same face mirrored, as in distractor_crossing."""
import numpy as np
import pytest

from services.common.lookalike import LookalikeWindow
from services.person_tracker.identity import HeadIdentity, IdentityParams
from services.person_tracker.tracker import PersonTracker
from tests.test_person_tracker_ccd import SIZE, synthetic_frame

POSE = np.array([320.0, 280.0, 110.0, 0.0])
SKIN, HAIR, EYE = np.array([215.0, 175.0, 145.0]), np.array([80.0, 55.0, 30.0]), np.array([40.0, 30.0, 30.0])


def face_frame(pose=POSE, *, mirrored=0.0, seed=0):
    """The presenter-coloured omega with a head painted in: skin, hair over the image-right side
    and the top, two eyes. ``mirrored`` ∈ [0, 1] blends towards the mirror image of that head."""
    img = synthetic_frame(pose, seed=seed).astype(float)
    H, W = SIZE
    x, y, h = pose[:3]
    ys, xs = np.mgrid[0:H, 0:W]
    u, v = (xs - x) / h, (ys - y) / h
    inside = (u / 0.24) ** 2 + ((v + 0.645) / 0.355) ** 2 <= 1.0

    def paint(uu):
        col = np.where(((uu > 0.06) | (v < -0.82))[..., None], HAIR, SKIN)
        eyes = (np.hypot(uu + 0.1, v + 0.62) < 0.03) | (np.hypot(uu - 0.02, v + 0.62) < 0.03)
        return np.where(eyes[..., None], EYE, col)

    head = (1.0 - mirrored) * paint(u) + mirrored * paint(-u)
    img[inside] = head[inside]
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _feed(ident, frames, t0=0.0, turn=0.0):
    return [ident.update(f, POSE, turn, t0 + k / 25.0) for k, f in enumerate(frames)]


def test_her_head_matches_frame_after_frame():
    ident = HeadIdentity()
    scores = _feed(ident, [face_frame(seed=k) for k in range(12)])
    assert scores[0] is None  # learnt on the first frame
    assert min(scores[1:]) > 0.95 and not ident.swapped


def test_a_look_alike_stepping_in_is_a_swap_and_her_return_clears_it():
    ident = HeadIdentity()
    _feed(ident, [face_frame(seed=k) for k in range(10)])
    other = face_frame(mirrored=1.0, seed=20)
    sc = ident.update(other, POSE, 0.0, 0.5)
    assert sc < ident.params.min_score and ident.swapped
    assert ident.update(face_frame(mirrored=1.0, seed=21), POSE, 0.0, 0.54) < 0.5 and ident.swapped
    # what stands there is not learnt meanwhile: her head matches again
    assert ident.update(face_frame(seed=22), POSE, 0.0, 0.58) > 0.9 and not ident.swapped


def test_her_own_slow_change_is_learnt_not_a_swap():
    """The same end state reached over 1.2 s (a turn the turn estimate does not resolve) is her."""
    ident = HeadIdentity()
    _feed(ident, [face_frame(seed=k) for k in range(10)])
    swapped = []
    for k in range(1, 40):
        ident.update(face_frame(mirrored=min(1.0, k / 30.0), seed=30 + k), POSE, 0.0, 0.4 + k / 25.0)
        swapped.append(ident.swapped)
    assert not any(swapped)
    assert ident.update(face_frame(mirrored=1.0, seed=99), POSE, 0.0, 2.0) > 0.9  # now the template


def test_a_swap_needs_a_template_that_had_matched():
    """Right after the template was learnt (an init, a turn) a low score re-learns it."""
    ident = HeadIdentity()
    _feed(ident, [face_frame(seed=k) for k in range(3)])  # 2 matches < mature_frames
    assert ident.update(face_frame(mirrored=1.0, seed=5), POSE, 0.0, 0.2) < 0.5
    assert not ident.swapped
    assert ident.update(face_frame(mirrored=1.0, seed=6), POSE, 0.0, 0.24) > 0.9  # learnt


def test_a_turn_beyond_the_tolerance_is_not_compared_but_learnt():
    ident = HeadIdentity()
    _feed(ident, [face_frame(seed=k) for k in range(10)])
    assert ident.update(face_frame(mirrored=1.0, seed=11), POSE, 0.5, 0.44) is None
    assert not ident.swapped and ident.turn == 0.5
    # while a swap is pending, a turn does not learn whatever stands there
    ident = HeadIdentity()
    _feed(ident, [face_frame(seed=k) for k in range(10)])
    ident.update(face_frame(mirrored=1.0, seed=11), POSE, 0.0, 0.44)
    assert ident.swapped
    assert ident.update(face_frame(mirrored=1.0, seed=12), POSE, 0.5, 0.48) is None
    assert ident.swapped and ident.turn == 0.0


def test_a_head_partly_outside_the_image_is_not_compared():
    ident = HeadIdentity()
    _feed(ident, [face_frame(seed=k) for k in range(6)])
    edge = np.array([5.0, 280.0, 110.0, 0.0])  # head half outside on the left
    assert ident.update(synthetic_frame(edge), edge, 0.0, 0.3) is None and not ident.swapped


def test_the_tracker_reports_a_swap_lost_and_keeps_the_identity_through_an_init():
    """The handover re-initializes a camera lost to a look-alike at the overhead estimate — where
    the look-alike still stands: the tracker must not take him for her; her return is tracking;
    after memory_s without her the head there is learnt afresh."""
    trk = PersonTracker()
    trk.init(POSE, 0.0)
    t = 0.0
    for k in range(12):
        t = k / 25.0
        assert trk.step(face_frame(seed=k), t).status == "tracking"
    est = trk.step(face_frame(mirrored=1.0, seed=40), t + 0.04)
    assert est.status == "lost" and est.identity < 0.5 and est.accepted
    trk.init(POSE, t + 0.08)  # the handover's re-init
    est = trk.step(face_frame(mirrored=1.0, seed=41), t + 0.08)
    assert est.status == "lost" and est.identity < 0.5
    assert trk.reference is None  # nothing of the look-alike is learnt …
    est = trk.step(face_frame(seed=42), t + 0.12)
    assert est.status == "tracking" and est.identity > 0.9
    assert trk.reference is not None  # … the appearance comes from her
    # a look-alike again, then her identity is forgotten after memory_s without her
    assert trk.step(face_frame(mirrored=1.0, seed=43), t + 0.16).status == "lost"
    later = t + 0.16 + trk.settings.identity.memory_s + 0.1
    trk.init(POSE, later)
    est = trk.step(face_frame(mirrored=1.0, seed=44), later)
    assert est.status == "tracking" and est.identity is None


def test_with_nobody_like_her_near_a_sudden_fall_is_her_own_change():
    """The same sudden change, with nobody who looks like her near her: learnt, not a swap; with
    someone near, a swap (the previous test's rule)."""
    for possible in (False, True):
        ident = HeadIdentity()
        _feed(ident, [face_frame(seed=k) for k in range(10)])
        sc = ident.update(face_frame(mirrored=1.0, seed=20), POSE, 0.0, 0.5, swap_possible=possible)
        assert sc < ident.params.min_score
        assert ident.swapped is possible and ident.waived == (0 if possible else 1)
        # without a swap the new look was learnt: it matches on the next frame
        nxt = ident.update(face_frame(mirrored=1.0, seed=21), POSE, 0.0, 0.54, swap_possible=possible)
        assert (nxt > 0.9) is (not possible)


def test_a_declared_swap_stands_when_the_look_alike_is_no_longer_seen_near():
    ident = HeadIdentity()
    _feed(ident, [face_frame(seed=k) for k in range(10)])
    ident.update(face_frame(mirrored=1.0, seed=20), POSE, 0.0, 0.5, swap_possible=True)
    assert ident.swapped
    assert ident.update(face_frame(mirrored=1.0, seed=21), POSE, 0.0, 0.54, swap_possible=False) < 0.5
    assert ident.swapped  # what stands there is still not her
    assert ident.update(face_frame(seed=22), POSE, 0.0, 0.58, swap_possible=False) > 0.9 and not ident.swapped


def test_the_tracker_follows_her_through_a_head_change_while_nobody_like_her_is_near():
    trk = PersonTracker()
    trk.init(POSE, 0.0)
    for k in range(12):
        trk.step(face_frame(seed=k), k / 25.0)
    trk.lookalike_near = False
    est = trk.step(face_frame(mirrored=1.0, seed=40), 0.5)
    assert est.status == "tracking" and est.identity < 0.5 and est.accepted
    trk.lookalike_near = True  # from here the changed look is her template: it matches
    assert trk.step(face_frame(mirrored=1.0, seed=41), 0.54).identity > 0.9


def test_the_lookalike_window_reads_the_overhead_people():
    w = LookalikeWindow(radius_m=2.0, memory_s=2.0)
    assert w.near(0.0)  # nothing known yet: someone may be near
    for k in range(25):
        w.observe(k / 25.0, "tracking", 0.0, 0.0, [[3.0, 0.0]])  # a look-alike 3 m away
    assert not w.near(0.96)
    w.observe(1.0, "tracking", 0.0, 0.0, [[1.5, 0.5]])  # … now 1.6 m from her
    assert not w.near(1.0)  # an estimate of the frame's own time is not read (lockstep order)
    assert w.near(1.04) and w.near(2.9)  # and for memory_s after
    for k in range(26, 100):
        w.observe(k / 25.0, "tracking", 0.0, 0.0, [])
    assert not w.near(3.96)
    w.observe(4.0, "ambiguous", 0.0, 0.0, [])
    assert w.near(4.04)
    w.observe(7.0, "lost", 0.0, 0.0, [])  # a lost overhead knows nothing of who is near
    assert w.near(7.04) and w.near(12.0)
    with pytest.raises(ValueError):
        LookalikeWindow(0.0, 1.0)


def test_without_the_identity_test_the_tracker_follows_the_look_alike():
    from dataclasses import replace
    trk = PersonTracker(replace(PersonTracker().settings, identity=None))
    trk.init(POSE, 0.0)
    for k in range(12):
        trk.step(face_frame(seed=k), k / 25.0)
    est = trk.step(face_frame(mirrored=1.0, seed=40), 0.5)
    assert est.status == "tracking" and est.identity is None


@pytest.mark.parametrize("bad", [dict(grid=(1, 5)), dict(box=(0.2, -0.2, -0.9, -0.4)), dict(min_score=1.0),
                                 dict(rate=1.5), dict(turn_tol=0.0), dict(memory_s=-1.0),
                                 dict(abrupt_frames=0), dict(stable_score=0.4)])
def test_bad_identity_params_are_refused(bad):
    with pytest.raises(ValueError, match="identity"):
        IdentityParams(**bad)
