"""Hand observations whose translation the neighbouring observations contradict (not in the paper).

A monocular estimator's depth can jump for one or two frames (a bad fit, a partly occluded hand) while the frames
around agree with each other. Such a frame, used as observed, becomes a keyframe of the motion completion and an
anchor of the alignment: the leading fill ends on it and takes its jump as its end velocity, and MRPE, aligned at
the first estimate, turns its error into an offset of every later frame.

``translation_outliers`` tests each observed frame against the trend of the observed frames around it: the
Theil-Sen line (per axis, the median of the pairwise slopes; one other outlier among the neighbours does not move
it) through up to ``neighbour_frames`` observed frames on each side within ``window_frames`` frames, the frame
itself left out; at the first and last observations the line comes from one side. The frame is an outlier when its
distance from the line's prediction exceeds max(``floor_m``, ``z`` sigma, a_max dt^2 / 2 e): sigma the robust
scatter (1.4826 x median) of those distances over the sequence (the estimator's own jitter sets the scale), e the
distance a unit acceleration puts between the frame and the line of those neighbours (the line fitted to x^2 at
the neighbours' frame offsets x, evaluated at 0: about 4.7 frames^2 between three frames on each side, 9.3 when
six on one side are extrapolated), so that a hand accelerating at up to ``max_acceleration_m_s2`` (an upper bound, not a typical peak) is never
rejected, the first estimate of a fast entry included. What is rejected is a frame, not an axis, and only the translation's evidence
decides: the optimizer then completes that frame like a missed one.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float

from .config import HandOutlierConfig


def theil_sen_predict(x: np.ndarray, y: np.ndarray, x0: float) -> np.ndarray:
    """The Theil-Sen line through (x, y) (y (n, d), per column) evaluated at ``x0``: slope = median of the pairwise
    slopes, intercept = median of y - slope x. n = 1: y itself (a constant)."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    if x.size == 1:
        return y[0].copy()
    i, j = np.triu_indices(x.size, 1)
    slope = np.median((y[j] - y[i]) / (x[j] - x[i])[:, None], axis=0)
    icpt = np.median(y - slope[None] * x[:, None], axis=0)
    return icpt + slope * x0


def acceleration_reach(offsets: np.ndarray) -> float:
    """How far (frames^2 per unit acceleration) a line fitted by least squares to x^2 / 1 at the frame
    ``offsets`` x (relative to the tested frame) passes from 0 at x = 0: the departure a constant acceleration a
    gives between the frame and its neighbours' line is a e / 2 (``e`` = 2 x this value / 2 = this value)."""
    x = np.asarray(offsets, np.float64)
    A = np.stack([np.ones_like(x), x], 1)
    coef, *_ = np.linalg.lstsq(A, x * x, rcond=None)
    return float(abs(coef[0]))


def trend_residuals(transl: Float[np.ndarray, "T 3"], observed: Bool[np.ndarray, "T"],
                    config: HandOutlierConfig, with_reach: bool = False):
    """Per observed frame, the distance (m) of its translation from the Theil-Sen line of its observed neighbours
    (module docstring); NaN on unobserved frames and where fewer than 2 neighbours are found. Up to
    ``neighbour_frames`` on each side; a side with fewer (the ends of the track, a gap) is made up from the other,
    so every line has up to 2 x ``neighbour_frames`` points and one outlier among them does not move it. With
    ``with_reach``: (residuals, per frame ``acceleration_reach`` of its neighbours' offsets, NaN where none)."""
    observed = np.asarray(observed, bool)
    transl = np.asarray(transl, np.float64)
    obs = np.flatnonzero(observed)
    out = np.full(observed.shape[0], np.nan)
    reach = np.full(observed.shape[0], np.nan)
    k, w = int(config.neighbour_frames), int(config.window_frames)
    for n, t in enumerate(obs):
        before = [int(u) for u in obs[max(0, n - 2 * k):n] if t - u <= w][::-1]
        after = [int(u) for u in obs[n + 1:n + 1 + 2 * k] if u - t <= w]
        nb_b = before[:max(k, 2 * k - len(after))]
        nb_a = after[:max(k, 2 * k - len(before))]
        nb = np.asarray(nb_b + nb_a, dtype=np.int64)
        if nb.size < 2:
            continue
        pred = theil_sen_predict(nb.astype(np.float64), transl[nb], float(t))
        out[t] = float(np.linalg.norm(transl[t] - pred))
        reach[t] = acceleration_reach(nb - t)
    return (out, reach) if with_reach else out


def translation_outliers(transl: Float[np.ndarray, "T 3"], observed: Bool[np.ndarray, "T"],
                         config: HandOutlierConfig, frame_period_s: float
                         ) -> tuple[Bool[np.ndarray, "T"], Float[np.ndarray, "T"], Float[np.ndarray, "T"]]:
    """(outlier mask, the per-frame threshold in m, the per-frame residuals) of the observed frames (module
    docstring), ``frame_period_s`` the time between frames. Threshold and residual are those of the first pass,
    except on a rejected frame: there, the ones it was rejected on. Rejected one at a time, the largest residual first, the residuals recomputed without it
    (an outlier next to a frame bends that frame's line), until none exceeds the threshold or ``max_fraction`` of
    the observed frames are rejected. Nothing is rejected when ``config.enabled`` is false or fewer than
    ``min_observed`` frames are observed."""
    observed = np.asarray(observed, bool)
    res0, reach = trend_residuals(transl, observed, config, with_reach=True)
    bad = np.zeros(observed.shape[0], bool)
    inf = np.full(observed.shape[0], np.inf)
    if not config.enabled or observed.sum() < config.min_observed:
        return bad, inf, res0
    r = res0[np.isfinite(res0)]
    if r.size == 0:
        return bad, inf, res0
    base = max(float(config.floor_m), float(config.z) * 1.4826 * float(np.median(r)))
    acc = 0.5 * float(config.max_acceleration_m_s2) * float(frame_period_s) ** 2

    def threshold(rch: np.ndarray) -> np.ndarray:
        return np.maximum(base, acc * np.nan_to_num(rch, nan=np.inf))

    cap = int(np.floor(config.max_fraction * observed.sum()))
    res, thr = res0, threshold(reach)
    thr_out, res_out = thr.copy(), res0.copy()
    while bad.sum() < cap:
        excess = np.where(np.isfinite(res) & ~bad, res - thr, -np.inf)
        worst = int(np.argmax(excess))
        if not excess[worst] > 0:
            break
        bad[worst] = True
        thr_out[worst], res_out[worst] = thr[worst], res[worst]
        res, reach = trend_residuals(transl, observed & ~bad, config, with_reach=True)
        thr = threshold(reach)
    return bad, thr_out, res_out
