"""The other people on the floor, for the overhead tracker: who else looks like the presenter, where
they go, and whether her identity is still certain. Pure: likelihood maps and times in, tracks and
a verdict out.

The paper's overhead tracker (Sec. III-D) follows one target, the presenter, with one particle set
weighted by the colour likelihood of her 3D box (eqs. 11–12). It names multi-person trackers as
related work ([3]–[5], e.g. BraMBLe, Isard & MacCormick) but does not model other people. The
colour likelihood is blind to a person in her clothes: both peaks score alike, and the Brownian
prediction (eq. 10) lets the cloud slide from her to him when he passes close. This module adds
what the paper leaves out, in the same terms (the paper's box and colour likelihood; no new cue):

- **Candidates.** The joint likelihood of eq. (12) (with the broad ``test_lam`` of the loss test)
  evaluated on a floor grid of ``cell_m`` around her estimate is a map of where someone who looks
  like her stands. Its local maxima (non-maximum suppression over ``nms_m``) that score at least
  ``peak_rel`` of her own box are people; the one within ``self_m`` of her estimate is her, and so
  is one the map joins to her without a valley (``valley_rel``: a lobe of her own box). Only
  someone in her colours can take her particles; a person in other clothes scores low on the map
  and is left to the colour likelihood, as in the paper.
- **Tracks of the others.** One constant-velocity (α–β) track per other person, greedy
  nearest-neighbour association within ``gate_m`` of its prediction, confirmed after
  ``confirm_frames`` hits, dropped after ``max_coast_s`` unseen (three times that while his
  prediction stays near her: merged with her, he is unseen for as long as the pass lasts). A candidate within ``self_m`` of
  her is never given to another person's track, so while the two blobs merge the other track
  *coasts* on its velocity: a passer-by keeps walking, which is what carries identity through a
  close crossing (motion continuity).
- **Mutual exclusion.** The presenter's particles that fall within ``exclusion_m`` of a confirmed
  other person's predicted position have their likelihood multiplied by ``exclusion_weight``
  (MacCormick & Blake's probabilistic exclusion principle, reduced to one person against a set of
  known others: a box cannot hold two people), so the cloud does not follow him.
- **Her own motion.** Her own α–β track, fed with the estimate while nobody is near, is predicted
  through an ambiguous spell; if the estimate ends up more than ``swap_m`` from that prediction
  while a peak of the map lies ``swap_margin_m`` nearer it, the cloud went with him: the filter is
  re-initialised on that peak (and his track takes the estimate's place). A slow passer-by can
  stay merged with her long enough for the cloud to cross despite the exclusion.
- **Ambiguity.** Her identity is *ambiguous* while a confirmed other person (seen or coasting) is
  within ``ambiguous_m`` of her estimate, and for ``clear_frames`` after the last such frame; the
  tracker then reports status ``ambiguous`` instead of ``tracking`` (its estimate still moves,
  but no consumer should act on it as hers). The confidence is 1 with nobody near and falls
  linearly to 0 as the nearest look-alike comes from ``ambiguous_m`` to ``exclusion_m``.

Departures from the brief's list: no per-camera background model (the colour map already finds
exactly the people that matter, and a background learnt with her standing in it would hold her;
the existing MOG2 option still masks the likelihood when enabled); no head/torso split of the
histogram and no height cue (a twin in her clothes and within 5 cm of her height matches both):
identity through a crossing rests on motion continuity and exclusion, and ``ambiguous`` says when
they cannot be trusted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class PeopleParams:
    enabled: bool = True
    radius_m: float = 1.6  # the candidate map covers this far around her estimate
    cell_m: float = 0.1
    peak_rel: float = 0.35  # a peak scoring at least this fraction of her own box is a person
    nms_m: float = 0.3  # two peaks closer than this are one person
    valley_rel: float = 0.6  # a peak is a second person only if the map dips below this between it and her
    self_m: float = 0.3  # the peak this close to her estimate is her
    gate_m: float = 0.45  # a candidate within this of a track's prediction continues it
    merge_gate_m: float = 0.15  # … and within this only, while the track is within ambiguous_m of her
    confirm_frames: int = 3
    max_coast_s: float = 2.0
    alpha: float = 0.5  # α–β position gain
    beta: float = 0.1  # α–β velocity gain (per frame)
    max_speed_mps: float = 2.0
    exclusion_m: float = 0.3
    exclusion_weight: float = 0.02
    ambiguous_m: float = 0.9
    clear_frames: int = 6
    # her own motion through an ambiguous spell: the estimate more than swap_m from where her own
    # track predicts her, and a peak of the map at least swap_margin_m nearer that prediction, means
    # the cloud went with him: it is re-initialised on that peak
    continuity: bool = True
    swap_m: float = 0.3
    swap_margin_m: float = 0.15

    def __post_init__(self) -> None:
        for name in ("radius_m", "cell_m", "nms_m", "self_m", "gate_m", "max_coast_s", "exclusion_m",
                     "ambiguous_m", "max_speed_mps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"people.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.valley_rel <= 1:
            raise ValueError(f"people.valley_rel must be in (0, 1], got {self.valley_rel}")
        if not 0 < self.peak_rel <= 1:
            raise ValueError(f"people.peak_rel must be in (0, 1], got {self.peak_rel}")
        if not (0 < self.alpha <= 1 and 0 <= self.beta <= 1):
            raise ValueError(f"people.alpha in (0, 1] and beta in [0, 1], got {self.alpha}, {self.beta}")
        if not 0 <= self.exclusion_weight <= 1:
            raise ValueError(f"people.exclusion_weight must be in [0, 1], got {self.exclusion_weight}")
        if not self.ambiguous_m > self.exclusion_m:
            raise ValueError(f"people.ambiguous_m must exceed exclusion_m, got {self.ambiguous_m} ≤ {self.exclusion_m}")
        if self.confirm_frames < 1 or self.clear_frames < 0:
            raise ValueError("people.confirm_frames must be ≥ 1 and clear_frames ≥ 0")


@dataclass
class PersonTrack:
    id: int
    pos: np.ndarray  # (2,) floor x, y
    vel: np.ndarray  # (2,) m/s
    t: float  # time of the last update
    last_seen: float = 0.0
    score: float = 0.0  # its peak's likelihood relative to hers, last seen

    def predict(self, t: float) -> np.ndarray:
        return self.pos + self.vel * (t - self.t)


@dataclass(frozen=True)
class PeopleVerdict:
    ambiguous: bool
    confidence: float  # 1: nobody who looks like her is near
    nearest_m: float | None  # the nearest confirmed other person from her estimate
    others: list[tuple[float, float]] = field(default_factory=list)  # confirmed others, x–y
    candidates: int = 0
    reinit_at: tuple[float, float] | None = None  # the cloud went with someone else: restart it here


def grid_states(centre, params: PeopleParams, z: float = 0.0) -> np.ndarray:
    """Floor states (M, 3) of the candidate map: cells of ``cell_m`` within ``radius_m`` of ``centre``."""
    r, c = params.radius_m, params.cell_m
    k = np.arange(-math.floor(r / c), math.floor(r / c) + 1) * c
    gx, gy = np.meshgrid(k, k, indexing="ij")
    keep = gx ** 2 + gy ** 2 <= r * r + 1e-9
    pts = np.stack([gx[keep] + centre[0], gy[keep] + centre[1], np.full(keep.sum(), z)], axis=1)
    return pts


def peaks(states: np.ndarray, lik: np.ndarray, own: float, params: PeopleParams,
          her=None) -> list[tuple[np.ndarray, float]]:
    """Local maxima of the candidate map scoring ≥ ``peak_rel``·``own``, strongest first, none two
    within ``nms_m``: (x–y, likelihood relative to ``own``). With ``her`` (x–y), a peak that the map
    joins to her without a valley (its minimum on the segment from her stays above ``valley_rel``
    of the lower end) is a lobe of her own box — from the oblique ceiling views a box shifted along
    a line of sight still covers her — not a second person, and is left out."""
    if own <= 0 or not np.isfinite(own):
        return []
    rel = np.asarray(lik, float) / own
    order = np.argsort(-rel)
    out: list[tuple[np.ndarray, float]] = []
    for i in order:
        if rel[i] < params.peak_rel:
            break
        p = states[i, :2]
        if all(np.hypot(*(p - q)) >= params.nms_m for q, _ in out):
            out.append((p.copy(), float(rel[i])))
    if her is None or not out:
        return out
    her = np.asarray(her, float)[:2]
    at = _map_lookup(states, rel, params.cell_m)
    kept = []
    for p, r in out:
        d = float(np.hypot(*(p - her)))
        if d < params.self_m:
            kept.append((p, r))
            continue
        u = np.linspace(0.0, 1.0, max(3, int(np.ceil(d / (0.5 * params.cell_m))) + 1))
        line = at(her[None, :] + u[:, None] * (p - her)[None, :])
        ends = min(r, float(line[0]))
        if float(line.min()) <= params.valley_rel * ends:
            kept.append((p, r))
    return kept


def _map_lookup(states: np.ndarray, values: np.ndarray, cell_m: float):
    """Nearest-cell lookup of a candidate map (``grid_states`` cells); 0 off the map."""
    origin = states[:, :2].min(axis=0)
    ij = np.round((states[:, :2] - origin) / cell_m).astype(int)
    grid = np.zeros(tuple(ij.max(axis=0) + 1))
    grid[ij[:, 0], ij[:, 1]] = values

    def at(xy: np.ndarray) -> np.ndarray:
        k = np.round((np.asarray(xy, float) - origin) / cell_m).astype(int)
        ok = (k >= 0).all(axis=1) & (k[:, 0] < grid.shape[0]) & (k[:, 1] < grid.shape[1])
        out = np.zeros(len(k))
        out[ok] = grid[k[ok, 0], k[ok, 1]]
        return out

    return at


class People:
    """The other people's tracks and the ambiguity verdict; one :meth:`update` per frame pair."""

    def __init__(self, params: PeopleParams):
        self.p = params
        self.tracks: list[PersonTrack] = []
        self._next_id = 1
        self._tentative: dict[int, int] = {}  # track id -> hits while not yet confirmed
        self._since_near = 10 ** 9  # frames since a confirmed other person was near her
        self._her: PersonTrack | None = None  # her own α–β track, fed only while she is alone

    def reset(self) -> None:
        self.tracks.clear()
        self._tentative.clear()
        self._since_near = 10 ** 9
        self._her = None

    def confirmed(self) -> list[PersonTrack]:
        return [tr for tr in self.tracks if tr.id not in self._tentative]

    def exclusion(self, states: np.ndarray, t: float) -> np.ndarray:
        """Likelihood factors (N,) for the presenter's particles at time ``t``: ``exclusion_weight``
        within ``exclusion_m`` of a confirmed other person's prediction, else 1."""
        f = np.ones(len(states))
        for tr in self.confirmed():
            q = tr.predict(t)
            f[np.hypot(states[:, 0] - q[0], states[:, 1] - q[1]) < self.p.exclusion_m] = self.p.exclusion_weight
        return f

    def update(self, t: float, her: np.ndarray, candidates: list[tuple[np.ndarray, float]]) -> PeopleVerdict:
        """One frame: ``her`` the presenter's x–y estimate, ``candidates`` the map's peaks."""
        p = self.p
        her = np.asarray(her, float)[:2]
        swap = self._continuity(t, her, candidates)
        if swap is not None:
            her = swap
        others = [(c, s) for c, s in candidates if np.hypot(*(c - her)) >= p.self_m]
        # greedy association, nearest pairs first
        pairs = sorted(((float(np.hypot(*(c - tr.predict(t)))), i, j) for i, tr in enumerate(self.tracks)
                        for j, (c, _) in enumerate(others)), key=lambda x: x[0])
        merging = {i for i, tr in enumerate(self.tracks) if np.hypot(*(tr.predict(t) - her)) < p.ambiguous_m}
        used_t, used_c = set(), set()
        for d, i, j in pairs:
            if d > (p.merge_gate_m if i in merging else p.gate_m) or i in used_t or j in used_c:
                continue
            used_t.add(i)
            used_c.add(j)
            tr = self.tracks[i]
            dt = max(t - tr.t, 1e-6)
            pred = tr.predict(t)
            resid = others[j][0] - pred
            tr.pos = pred + p.alpha * resid
            if i not in merging:  # near her the map's peaks blend the two: his walk is kept as it was
                tr.vel = tr.vel + (p.beta / dt) * resid
            speed = float(np.hypot(*tr.vel))
            if speed > p.max_speed_mps:
                tr.vel *= p.max_speed_mps / speed
            tr.t = tr.last_seen = t
            tr.score = others[j][1]
            if tr.id in self._tentative:
                self._tentative[tr.id] += 1
                if self._tentative[tr.id] >= p.confirm_frames:
                    del self._tentative[tr.id]
        keep = []
        for i, tr in enumerate(self.tracks):
            if i in used_t:
                keep.append(tr)
            elif tr.id in self._tentative:
                continue  # a tentative track not seen again: noise
            elif t - tr.last_seen <= p.max_coast_s or (
                    t - tr.last_seen <= 3 * p.max_coast_s and np.hypot(*(tr.predict(t) - her)) < p.ambiguous_m):
                tr.pos, tr.t = tr.predict(t), t  # coasting (merged with her: kept longer, or hidden)
                keep.append(tr)
        self.tracks = keep
        crowded = any(np.hypot(*(tr.pos - her)) < p.ambiguous_m for tr in self.confirmed())
        for j, (c, s) in enumerate(others):
            if j in used_c or any(np.hypot(*(c - tr.pos)) < p.nms_m for tr in self.tracks):
                continue
            if crowded and np.hypot(*(c - her)) < p.ambiguous_m:
                continue  # a peak between her and a known person near her: the two blended, nobody new
            tr = PersonTrack(self._next_id, c.copy(), np.zeros(2), t, last_seen=t, score=s)
            self._next_id += 1
            self.tracks.append(tr)
            self._tentative[tr.id] = 1
            if p.confirm_frames <= 1:
                del self._tentative[tr.id]
        conf = self.confirmed()
        dists = [float(np.hypot(*(tr.pos - her))) for tr in conf]
        nearest = min(dists) if dists else None
        near = nearest is not None and nearest < p.ambiguous_m
        self._since_near = 0 if near else self._since_near + 1
        ambiguous = p.enabled and self._since_near <= p.clear_frames
        if nearest is None:
            confidence = 1.0
        else:
            confidence = float(np.clip((nearest - p.exclusion_m) / (p.ambiguous_m - p.exclusion_m), 0.0, 1.0))
        return PeopleVerdict(ambiguous=ambiguous, confidence=confidence if not ambiguous else min(confidence, 0.5),
                             nearest_m=nearest, others=[(float(tr.pos[0]), float(tr.pos[1])) for tr in conf],
                             candidates=len(candidates),
                             reinit_at=None if swap is None else (float(swap[0]), float(swap[1])))

    def _continuity(self, t: float, est: np.ndarray, candidates) -> np.ndarray | None:
        """Her own track: fed with the estimate while nobody is near (α–β), predicted through an
        ambiguous spell. During the spell, a peak of the map much nearer her prediction than the
        estimate is where she is (the cloud went with him): returned, else None."""
        p = self.p
        alone = self._since_near > p.clear_frames
        h = self._her
        if h is None:
            self._her = PersonTrack(0, est.copy(), np.zeros(2), t, last_seen=t)
            return None
        if alone:
            dt = max(t - h.t, 1e-6)
            resid = est - h.predict(t)
            h.pos = h.predict(t) + p.alpha * resid
            h.vel = h.vel + (p.beta / dt) * resid
            speed = float(np.hypot(*h.vel))
            if speed > p.max_speed_mps:
                h.vel *= p.max_speed_mps / speed
            h.t = h.last_seen = t
            return None
        if not (p.enabled and p.continuity):
            return None
        pred = h.predict(t)
        d_est = float(np.hypot(*(est - pred)))
        if d_est <= p.swap_m:
            return None
        best = min(candidates, key=lambda c: float(np.hypot(*(c[0] - pred))), default=None)
        if best is None:
            return None
        d = float(np.hypot(*(best[0] - pred)))
        if d < p.swap_m and d < d_est - p.swap_margin_m:
            # the person the estimate followed is someone else: his track continues from there
            near = min(self.confirmed(), key=lambda tr: float(np.hypot(*(tr.pos - best[0]))), default=None)
            if near is not None and np.hypot(*(near.pos - best[0])) < p.gate_m:
                near.pos = est.copy()
            return best[0].copy()
        return None
