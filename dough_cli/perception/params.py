"""The featurisation's tuning, shared by the table fit (`table`) and the dough's features (`features`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class PerceptionParams:
    """Tuning of the featurisation; the defaults suit an SR305 at 0.4-0.8 m (lengths in m)."""

    plane_stride: int = 8  # pixel stride of the subsample the table plane is fitted on
    plane_hypotheses: int = 32  # random 3-point planes scored by their median residual
    plane_score_points: int = 1000  # subsample points each hypothesis is scored on
    plane_inlier_k: float = 3.0  # refit on points within k noise sigmas of the plane
    plane_min_inliers: float = 0.3  # share of the subsample the table must explain
    # A table plane carried over from an earlier frame is kept while the scatter about it stays
    # within this many times the noise it was fitted with; a moved table or camera exceeds it.
    plane_recheck_ratio: float = 1.5
    margin_k: float = 4.0  # dough: more than margin_k noise sigmas above the table
    margin_floor: float = 0.0015  # ... and more than this (m)
    min_noise: float = 0.00005  # lower bound on the measured noise (m at 0.5 m): quantisation
    max_noise: float = 0.003  # a "table" scattering more than this (m at 0.5 m) is not one
    min_cluster_px: int = 20  # smaller connected groups of dough pixels are noise
    link_px: float = 5.0  # neighbouring pixels are connected within this many footprints in space,
    link_height: float = 3.0  # ... or when both stand this many margins above the table
    border_px: int = 2  # dough this close to the image edge is cut off
    top_window_px: int = 5  # side of the pixel window heights are averaged over
    top_band_k: float = 3.0  # plateau: window means within sqrt(2 ln n) + k sigmas of the highest
    top_band_floor: float = 0.0003  # ... or within this (m)
    # (x_h, y_h): "highest" is the paper's highest point (the highest window's centre; on a uniform
    # log noise picks where along the ridge); "plateau_centre" the middle of the top plateau.
    top_point: Literal["highest", "plateau_centre"] = "highest"


DEFAULT_PARAMS = PerceptionParams()
