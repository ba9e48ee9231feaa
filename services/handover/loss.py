"""Loss detection by a likelihood test with an adaptive reference (paper Sec. III-E; issue 7 §1).

Applied to every camera tracker and to the overhead tracker, on the likelihood of the estimated
state P(z | s̄_t):

- lost when P(z | s̄_t) < P_min = ``p_min_pct`` % (10 %) of P_ref;
- P_ref starts at the maximum likelihood observed during the first ``init_frames`` frames after
  an initialisation;
- P_ref is slowly adapted (exponential smoothing with ``adapt_rate`` per frame) while the last
  likelihood is ≥ ``adapt_pct`` % (60 %) of P_ref, to follow posture, light and shading changes.

Additions beyond the paper (configurable, defaults keep the paper's behaviour apart from the
hysteresis): ``confirm_frames`` consecutive low frames before a loss is declared (1 = the
paper's immediate test); once lost, the state is kept — never adapted — until a re-initialisation
(:meth:`LossTest.reinit`, keeps P_ref: a re-found presenter is compared with the presenter, not
with whatever the re-initialisation found) or until the likelihood is back at ≥ ``recover_pct`` %
of P_ref for ``confirm_frames`` frames (None disables self-recovery).
Pure: likelihoods in, decisions out; no clock.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class LossParams:
    p_min_pct: float = 10.0
    adapt_pct: float = 60.0
    adapt_rate: float = 0.02
    init_frames: int = 5
    confirm_frames: int = 1
    recover_pct: float | None = 60.0

    def __post_init__(self) -> None:
        if not 0 < self.p_min_pct < 100:
            raise ValueError(f"p_min_pct must be in (0, 100), got {self.p_min_pct}")
        if not 0 < self.adapt_pct <= 1000:
            raise ValueError(f"adapt_pct must be in (0, 1000], got {self.adapt_pct}")
        if not 0 <= self.adapt_rate <= 1:
            raise ValueError(f"adapt_rate must be in [0, 1], got {self.adapt_rate}")
        if self.init_frames < 1:
            raise ValueError(f"init_frames must be ≥ 1, got {self.init_frames}")
        if self.confirm_frames < 1:
            raise ValueError(f"confirm_frames must be ≥ 1, got {self.confirm_frames}")
        if self.recover_pct is not None and not self.p_min_pct <= self.recover_pct:
            raise ValueError(f"recover_pct must be ≥ p_min_pct ({self.p_min_pct}), got {self.recover_pct}")


@dataclass(frozen=True)
class LossDecision:
    lost: bool
    changed: bool  # lost ↔ tracking transition at this frame
    likelihood: float
    p_ref: float
    p_min: float
    adapted: bool
    initializing: bool

    @property
    def ratio(self) -> float:
        return self.likelihood / self.p_ref if self.p_ref > 0 else 0.0


@dataclass
class LossTest:
    params: LossParams = field(default_factory=LossParams)
    p_ref: float = 0.0
    lost: bool = False
    _init_left: int = 0
    _low: int = 0
    _high: int = 0

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """A fresh initialisation (new target): P_ref is learned again from the next frames."""
        self.p_ref = 0.0
        self.lost = False
        self._init_left = self.params.init_frames
        self._low = self._high = 0

    def reinit(self) -> None:
        """Re-initialised onto the same target (handover): tracking again, P_ref kept."""
        self.lost = False
        self._low = self._high = 0
        if self.p_ref <= 0:
            self._init_left = self.params.init_frames

    def mark_lost(self) -> None:
        """The owner knows the target is lost (e.g. a global re-search was started); P_ref kept."""
        if self.p_ref <= 0:
            self.reset()
            return
        self.lost = True
        self._low = self._high = 0

    @property
    def p_min(self) -> float:
        return self.params.p_min_pct / 100.0 * self.p_ref

    def update(self, likelihood: float) -> LossDecision:
        """Test one frame's P(z | s̄_t); a NaN or negative likelihood counts as zero."""
        lik = float(likelihood)
        if not math.isfinite(lik) or lik < 0:
            lik = 0.0
        p = self.params
        was_lost = self.lost
        adapted = False
        if self._init_left > 0:
            self.p_ref = max(self.p_ref, lik)
            self._init_left -= 1
            return LossDecision(False, False, lik, self.p_ref, self.p_min, False, True)
        if not self.lost:
            if lik < self.p_min:
                self._low += 1
                if self._low >= p.confirm_frames:
                    self.lost = True
                    self._high = 0
            else:
                self._low = 0
                if lik >= p.adapt_pct / 100.0 * self.p_ref:
                    self.p_ref += p.adapt_rate * (lik - self.p_ref)
                    adapted = True
        elif p.recover_pct is not None:
            if lik >= p.recover_pct / 100.0 * self.p_ref:
                self._high += 1
                if self._high >= p.confirm_frames:
                    self.lost = False
                    self._low = 0
            else:
                self._high = 0
        return LossDecision(self.lost, self.lost != was_lost, lik, self.p_ref, self.p_min, adapted, False)
