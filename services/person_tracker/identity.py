"""Short-term identity of the tracked presenter: her head's appearance (an addition).

Why: the paper's loss test (Sec. III-E) compares the likelihood of the estimate with its
reference, and the CCD likelihood (ccd.py, with the interior colour match) judges *a* head and
shoulders of the presenter's colours. A second person dressed like her who walks through her
mark shows the camera an outline of her size, colours and position: on bench/handover.py
distractor_crossing cam2 the likelihood stays at 0.43–0.58 of a 0.75 reference while the
look-alike hides her (visible fraction 0.14–0.3), and the loss was never declared. What differs
is the face: the head seen at the same turn looks different.

The model: a patch of the head sampled on a fixed grid in the omega's own frame (model units of
h, neck point at the origin, omega.py), so it does not depend on her image position, scale or
roll; its score is the zero-mean normalised cross-correlation (NCC, over the three colour
channels together) with a template learnt from her. The template is only valid at the turn u it
was learnt at — a presenter turning away shows the back of her head (measured: NCC 0.95 → 0.01
within six frames as she turns to walk off, leave_and_return) — so the score is taken only while
the fitted turn stays within ``turn_tol`` of the template's; beyond it the template is learnt
again at the new turn. While the score is ≥ ``min_score`` the template adapts at ``rate`` per
frame (lighting, a slow turn).

The identity outlives a re-initialization for ``memory_s``: the first fits after the handover's
re-init from the overhead estimate are compared with the head the tracker was following, so an
init onto the look-alike who still stands in front of her is rejected again instead of learnt.
After a longer absence (the presenter walked off and back, seen from another side) the template
is learnt afresh.

A swap is a *sudden* fall (:class:`HeadIdentity`): her own head scores as low as another's
while she turns (u = sin²φ is the same for her face and the back of her head, so the turn test
does not catch every turn). Measured on the handover bench's dumped frames replayed through the
tracker (bench/handover.py --dump-frames, bench/replay.py): on distractor_crossing
cam2 the score falls from 0.98 to 0.40 in two frames as the look-alike covers her; her own head,
on the frames she was tracked ≥ 0.8 visible in the eight runs, stays ≥ 0.75 except while she
turns (down to 0.09, leave_and_return cam1), where a plain threshold of 0.5 fell on 58 frames
and the sudden-fall rule on none. The bench then: distractor_crossing cam2's loss declared
2 frames after the visible fraction fell below 0.3 (5 without), 0 false losses in every row.

Someone who looks like her is what the swap rule is for: a person in other clothes lowers the
interior colour match and is refused by the occlusion test. So where the studio knows who else is
on the floor, a swap needs someone in her colours near her: ``update`` takes ``swap_possible``
(the person-tracker service sets it from the overhead tracker's list of people who look like her,
service.py ``lookalike_gate``, services/common/lookalike.py), and with nobody such near a sudden
fall is her own appearance changing — the template is learnt again, as after a slow fall.
Measured on the closed-loop bench's generated scenarios of the tuning set (gen_mixed_1, 60 s):
11 of the 19 losses declared while she was ≥ 0.8 visible were head-identity swaps on a fit on her
(centre error ≤ 0.03·h, h within 5 %), each with nobody in her colours within 2 m in the
overhead's estimates of the 2 s before; with the gate and the handover's rule below, rx90's ROI
hold there went from 93.0 % to 94.3 % and rx160l's from 91.3 % to 95.0 %. The cost, measured on bench/handover.py
distractor_crossing: the overhead judges her colours over the whole body, so a man in her shirt
but other trousers is not on its list; as he passes in front of her, cam2's loss is declared
5 frames late (2 before) and 2 of its 3 loss episodes go undeclared — the fit stays where she
stands (no wrong-target lock), and the handover re-anchors a track that leaves the overhead
estimate, since a matching head no longer overrules the overhead while nobody like her is near.

Limits: this is a template of her head, not a re-identification model. A look-alike with her face
seen at her turn passes it; her head snapped aside within three frames while her shoulders stay
(a quick glance: the fitted turn follows the shoulders) looks like a swap — the camera then holds
until her head matches again, ``memory_s`` at most. The simulated presenter does not glance.

Pure: images in, scores out.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .ccd import bilinear

__all__ = ["IdentityParams", "HeadIdentity"]


@dataclass(frozen=True)
class IdentityParams:
    # the head patch: a grid of (columns, rows) over x ∈ box[0:2], y ∈ box[2:4] in model units
    # (the head spans |x| ≤ 0.24, y from −1 (top) to −0.29 (chin), omega.OmegaProportions)
    grid: tuple[int, int] = (10, 14)
    box: tuple[float, float, float, float] = (-0.2, 0.2, -0.93, -0.37)
    min_score: float = 0.5     # NCC below this: another head (see the module docstring)
    rate: float = 0.1          # per-frame adaptation of the template while it matches
    turn_tol: float = 0.15     # the score is taken only while |u − u_template| ≤ this
    memory_s: float = 2.0      # the identity outlives a re-initialization this long
    # a swap is a fall below min_score within abrupt_frames of a score ≥ stable_score, on a
    # template that had matched for mature_frames (the presenter's own turns fall slower)
    abrupt_frames: int = 3
    stable_score: float = 0.85
    mature_frames: int = 5

    def __post_init__(self) -> None:
        if len(self.grid) != 2 or min(self.grid) < 2:
            raise ValueError(f"identity grid must be two sizes ≥ 2, got {self.grid!r}")
        x0, x1, y0, y1 = self.box
        if not (x0 < x1 and y0 < y1):
            raise ValueError(f"identity box must be (x0 < x1, y0 < y1), got {self.box!r}")
        if not -1 < self.min_score < 1 or not 0 <= self.rate <= 1:
            raise ValueError("identity min_score must be in (-1, 1) and rate in [0, 1]")
        if self.turn_tol <= 0 or self.memory_s < 0:
            raise ValueError("identity turn_tol must be > 0 and memory_s ≥ 0")
        if self.abrupt_frames < 1 or self.mature_frames < 0 or not self.min_score < self.stable_score < 1:
            raise ValueError("identity abrupt_frames must be ≥ 1, mature_frames ≥ 0 and "
                             "min_score < stable_score < 1")


class HeadIdentity:
    """The presenter's head template and its NCC score; :meth:`update` once per accepted fit.

    ``swapped``: another head took hers — set when the score falls below ``min_score`` within
    ``abrupt_frames`` of a score ≥ ``stable_score`` on a template that had matched for
    ``mature_frames``; cleared when her head matches again (or the identity is forgotten after
    ``memory_s``). A score that falls slowly, or right after the template was learnt, is her own
    appearance changing (a turn the turn estimate does not resolve: u = sin²φ is the same for her
    face and the back of her head): the template is learnt again from that frame."""

    def __init__(self, params: IdentityParams | None = None) -> None:
        self.params = p = params or IdentityParams()
        u, v = np.meshgrid(np.linspace(p.box[0], p.box[1], p.grid[0]),
                           np.linspace(p.box[2], p.box[3], p.grid[1]))
        self._points = np.c_[u.ravel(), v.ravel()]
        self.template: np.ndarray | None = None
        self.turn = 0.0              # u of the template
        self.last_match = -np.inf    # frame time the template last matched (or was learnt)
        self.matched = 0             # frames the template has matched since it was learnt
        self.swapped = False
        self.waived = 0              # sudden falls not taken for a swap: nobody like her was near
        self._recent: deque[float] = deque(maxlen=p.abrupt_frames)

    def sample(self, image: np.ndarray, pose: np.ndarray) -> np.ndarray | None:
        """The head patch (N, 3) at ``pose`` (x, y, h, θ), None if part of it is outside the image."""
        x, y, h, th = (float(v) for v in pose[:4])
        c, s = np.cos(th), np.sin(th)
        xy = np.array([x, y]) + h * self._points @ np.array([[c, s], [-s, c]])
        colours, ok = bilinear(image, xy)
        return colours.astype(float) if ok.all() else None

    def score(self, patch: np.ndarray) -> float:
        """NCC of ``patch`` with the template, in [−1, 1] (0 for a flat patch)."""
        a = patch - patch.mean(0)
        b = self.template - self.template.mean(0)
        den = float(np.sqrt((a * a).sum() * (b * b).sum()))
        return float((a * b).sum() / den) if den > 1e-9 else 0.0

    def remembered(self, t: float) -> bool:
        return self.template is not None and t - self.last_match <= self.params.memory_s

    def _learn(self, patch: np.ndarray, turn: float, t: float) -> None:
        self.template, self.turn, self.last_match = patch, float(turn), float(t)
        self.matched, self.swapped = 0, False
        self._recent.clear()

    def update(self, image: np.ndarray, pose: np.ndarray, turn: float, t: float,
               swap_possible: bool = True) -> float | None:
        """Score the head at ``pose`` (fitted turn ``turn``, frame time ``t``) against the template,
        adapt or re-learn it and update :attr:`swapped`. None when not compared: no template
        remembered or the presenter turned (the template is learnt from this frame, unless a
        swap is pending), or the head partly outside the image. ``swap_possible`` False (nobody
        who looks like her is near her): a sudden fall is not a swap; a swap already declared
        stands until her head matches again."""
        p = self.params
        patch = self.sample(image, pose)
        if patch is None:
            return None
        if not self.remembered(t):
            self._learn(patch, turn, t)
            return None
        if abs(turn - self.turn) > p.turn_tol:
            if not self.swapped:  # while swapped, whatever stands there is not learnt
                self._learn(patch, turn, t)
            return None
        sc = self.score(patch)
        if sc >= p.min_score:
            self.template = (1.0 - p.rate) * self.template + p.rate * patch
            self.last_match, self.swapped = float(t), False
            self.matched += 1
        elif not self.swapped:
            sudden = self.matched >= p.mature_frames and bool(self._recent) and max(self._recent) >= p.stable_score
            if sudden and swap_possible:
                self.swapped = True
            else:
                self.waived += sudden
                self._learn(patch, turn, t)
        self._recent.append(sc)
        return sc
