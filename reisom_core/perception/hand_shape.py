"""Per-sequence hand shape (betas) for the CPU hand stage, kept only where the sequence's own evidence supports it.

MediaPipe's metric landmarks give bone lengths, but their scale and proportions vary with the view (on one real
DexYCB sequence the palm read 64 to 106 mm across four views of one hand; a far, small hand gave a shape 33 %
too small). So a shape fitted to them is a candidate, checked before it is used:

1. Collect: the bone lengths of ``betas_frames`` detections of one side; the candidate is fitted to their median
   (``hand_fit.fit_betas_to_bones``: the template as a prior, each beta within +-``betas_max``; the betas are
   unit-variance, so that bound is that many standard deviations).
2. Check, on the next ``betas_check_frames`` detections, which the candidate was not fitted to: each is fitted
   cold with betas 0, with half the candidate and with the candidate, and scored by the observations' residual
   alone (``FitResult.evidence_cost``: 2D keypoints + the hand's own depth points; not MediaPipe's relative 3D,
   which gave the bone lengths). The lowest summed residual wins; betas 0 wins ties.
3. If betas 0 wins, the check frames' bone lengths give the next candidate, checked on the detections after
   them, up to ``betas_attempts`` candidates; then the shape stays at betas 0.
No ground truth is involved: every choice is made on the sequence's own evidence, on frames the candidate was not
fitted to. Until a candidate is accepted the hand is fitted with betas 0.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from jaxtyping import Float

from .config import MediaPipeHandConfig
from .hand_fit import PointSkeleton, fit_betas_to_bones

log = logging.getLogger(__name__)

# the shapes a check compares, as multiples of the candidate (0 = the template)
CHECK_SCALES = (0.0, 0.5, 1.0)


@dataclass
class ShapeAttempt:
    """One candidate shape and its check: summed evidence residual per scale of the candidate (CHECK_SCALES)."""

    candidate: Float[np.ndarray, "10"]
    costs: list[float] = field(default_factory=lambda: [0.0] * len(CHECK_SCALES))
    frames_checked: int = 0
    chosen_scale: float | None = None


class SequenceShape:
    """The evidence-checked shape of one hand side over a sequence (see the module doc).

    ``observe`` is called once per detection of the side with its bone lengths and a callable giving the evidence
    residual of a cold fit of that detection with given betas; it returns new betas when a candidate is accepted
    (else None). ``betas`` is the shape in use."""

    def __init__(self, skeleton: PointSkeleton, config: MediaPipeHandConfig) -> None:
        self.skeleton = skeleton
        self.config = config
        self.betas = np.zeros(skeleton.shapedirs.shape[-1])
        self.attempts: list[ShapeAttempt] = []
        self._bones: list[np.ndarray] = []
        self.done = config.betas_frames <= 0

    def _candidate(self) -> np.ndarray:
        cfg = self.config
        return fit_betas_to_bones(self.skeleton, np.median(self._bones, 0), prior=cfg.betas_prior,
                                  bound=cfg.betas_max)

    def observe(self, bones: Float[np.ndarray, "20"],
                evidence_of: Callable[[np.ndarray], float]) -> np.ndarray | None:
        if self.done:
            return None
        cfg = self.config
        checking = self.attempts and self.attempts[-1].chosen_scale is None
        if checking:
            a = self.attempts[-1]
            for k, s in enumerate(CHECK_SCALES):
                a.costs[k] += float(evidence_of(s * a.candidate))
            a.frames_checked += 1
        self._bones.append(np.asarray(bones, np.float64))
        if not checking:
            if len(self._bones) >= cfg.betas_frames:
                self.attempts.append(ShapeAttempt(self._candidate()))
                self._bones = []
                if cfg.betas_check_frames <= 0:  # no check asked for: the candidate as it is
                    self.attempts[-1].chosen_scale = 1.0
                    return self._accept(self.attempts[-1].candidate)
            return None
        if a.frames_checked < cfg.betas_check_frames:
            return None
        best = int(np.argmin(a.costs))  # the first (betas 0) on a tie
        a.chosen_scale = CHECK_SCALES[best]
        log.info("hand shape: candidate %s, evidence residual over %d held-out detections %s -> scale %.1f",
                 np.round(a.candidate, 2).tolist(), a.frames_checked, np.round(a.costs, 2).tolist(), a.chosen_scale)
        if a.chosen_scale > 0:
            return self._accept(a.chosen_scale * a.candidate)
        if len(self.attempts) >= cfg.betas_attempts:
            self.done = True
            return None
        # the check frames' bone lengths (not fitted to by the rejected candidate) make the next candidate
        self.attempts.append(ShapeAttempt(self._candidate()))
        self._bones = []
        return None

    def summary(self) -> dict:
        """The shape in use and every candidate's check (for benchmark reports)."""
        return {"betas": [round(float(b), 3) for b in self.betas],
                "attempts": [{"candidate": [round(float(b), 3) for b in a.candidate],
                              "evidence_cost": dict(zip((str(s) for s in CHECK_SCALES),
                                                        (round(c, 3) for c in a.costs))),
                              "frames_checked": a.frames_checked, "chosen_scale": a.chosen_scale}
                             for a in self.attempts]}

    def _accept(self, betas: np.ndarray) -> np.ndarray:
        self.betas = np.asarray(betas, np.float64).copy()
        self.done = True
        return self.betas.copy()
