"""Loss test of paper Sec. III-E / issue 7 §1 on scripted likelihood sequences."""
import math

import pytest

from services.handover.loss import LossParams, LossTest


def run(test: LossTest, seq):
    return [test.update(v) for v in seq]


def test_reference_starts_at_the_maximum_of_the_initialisation_frames():
    t = LossTest(LossParams(init_frames=4))
    ds = run(t, [0.5, 0.9, 0.7, 0.8])
    assert all(d.initializing and not d.lost for d in ds)
    assert t.p_ref == pytest.approx(0.9)
    assert t.p_min == pytest.approx(0.09)


@pytest.mark.parametrize("p_min_pct", [5.0, 10.0, 25.0])
def test_lost_exactly_below_p_min(p_min_pct):
    t = LossTest(LossParams(p_min_pct=p_min_pct, init_frames=1, adapt_rate=0.0, recover_pct=None))
    t.update(1.0)
    thr = p_min_pct / 100.0
    d = t.update(thr * 1.001)
    assert not d.lost
    d = t.update(thr * 0.999)
    assert d.lost and d.changed
    d = t.update(0.9)  # no self-recovery configured: stays lost until re-initialised
    assert d.lost and not d.changed


def test_loss_declared_within_confirm_frames():
    t = LossTest(LossParams(init_frames=1, confirm_frames=3, recover_pct=None))
    t.update(1.0)
    ds = run(t, [0.05, 0.05, 0.05])
    assert [d.lost for d in ds] == [False, False, True]
    # a single low frame amid good ones is not a loss
    t2 = LossTest(LossParams(init_frames=1, confirm_frames=2))
    t2.update(1.0)
    assert not any(d.lost for d in run(t2, [0.05, 0.9, 0.05, 0.9, 0.05, 0.9]))


def test_reference_adapts_slowly_only_while_likelihood_is_comparable():
    rate = 0.1
    t = LossTest(LossParams(init_frames=1, adapt_pct=60.0, adapt_rate=rate))
    t.update(1.0)
    d = t.update(0.7)  # ≥ 60 %: adapt towards 0.7
    assert d.adapted and t.p_ref == pytest.approx(1.0 + rate * (0.7 - 1.0))
    before = t.p_ref
    d = t.update(0.5 * before)  # < 60 %, > 10 %: neither lost nor adapted
    assert not d.adapted and not d.lost and t.p_ref == before


def test_slow_drift_is_followed_but_a_sudden_drop_is_a_loss():
    # posture/light drift: likelihood decays 1 %/frame to 5 % of the start — followed, never lost
    t = LossTest(LossParams(init_frames=1, adapt_rate=0.05))
    t.update(1.0)
    drift = [1.0 * 0.99 ** k for k in range(1, 300)]
    ds = run(t, drift)
    assert not any(d.lost for d in ds)
    assert t.p_ref < 0.1  # P_ref followed the drift
    # then the presenter is occluded: likelihood falls to 5 % of the current level
    d = t.update(drift[-1] * 0.05)
    assert d.lost
    # without adaptation the same drift would have been a (false) loss
    t0 = LossTest(LossParams(init_frames=1, adapt_rate=0.0))
    t0.update(1.0)
    assert any(d.lost for d in run(t0, drift))


def test_recovery_and_reinit_keep_the_reference():
    t = LossTest(LossParams(init_frames=1, recover_pct=60.0, confirm_frames=1))
    t.update(1.0)
    assert t.update(0.01).lost
    p_ref = t.p_ref
    assert t.update(0.5).lost  # 50 % < recovery level 60 %
    assert t.p_ref == p_ref  # never adapted while lost
    d = t.update(0.65)
    assert not d.lost and d.changed
    assert t.update(0.02).lost
    t.reinit()
    assert not t.lost and t.p_ref == p_ref
    assert not t.update(0.5).initializing  # reinit does not re-learn P_ref
    t.reset()
    assert t.p_ref == 0.0 and t.update(0.3).initializing


@pytest.mark.parametrize("bad", [math.nan, -1.0, math.inf * 0])
def test_invalid_likelihood_counts_as_zero(bad):
    t = LossTest(LossParams(init_frames=1))
    t.update(1.0)
    assert t.update(bad).lost


@pytest.mark.parametrize("kw", [dict(p_min_pct=0), dict(p_min_pct=100), dict(adapt_rate=1.5),
                                dict(init_frames=0), dict(confirm_frames=0), dict(recover_pct=5.0)])
def test_bad_parameters_are_refused(kw):
    with pytest.raises(ValueError):
        LossParams(**kw)


def test_mark_lost_keeps_the_reference_or_relearns_when_there_is_none():
    t = LossTest(LossParams(init_frames=1, recover_pct=60.0))
    t.mark_lost()  # nothing learned yet: a fresh initialisation
    assert not t.lost and t.update(0.8).initializing
    t.mark_lost()
    assert t.lost and t.p_ref == pytest.approx(0.8)
    assert t.update(0.3).lost and not t.update(0.7).lost
