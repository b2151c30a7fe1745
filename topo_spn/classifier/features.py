"""Rotation-invariant descriptors of a scan (:class:`~topo_spn.classifier.scan.Scan`).

A place looks the same whatever way the robot faces, so every feature is unchanged when the
rays are shifted circularly (a rotation by a multiple of the ray spacing) and changes little
for other rotations. :data:`FEATURES` names them, one line each, in column order.
"""

from __future__ import annotations

import numpy as np

from topo_spn.classifier.scan import RayEnd, Scan, ScanError

HARMONICS = range(1, 7)  # periods 360 down to 60 degrees; finer ones are mostly clutter
QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9)
JUMP = 1.0  # m: a range step this large between neighbouring rays is an opening or an edge

FEATURES: tuple[tuple[str, str], ...] = (
    *((f"fourier_{k}", f"amplitude (m) of harmonic {k} of the ranges over the angle") for k in HARMONICS),
    *((f"range_q{round(q * 100):02d}", f"{q:.0%} quantile of the ranges (m)") for q in QUANTILES),
    ("range_mean", "mean range (m)"),
    ("range_std", "standard deviation of the ranges (m)"),
    ("clearance", "minimum range (m): distance to the nearest obstacle"),
    ("free_area", "area (m^2) of the polygon through the ray end points: the free space seen"),
    ("compactness", "4 pi area / perimeter^2 of that polygon: 1 for a disc, small for ragged or thin shapes"),
    ("elongation", "sqrt of the end points' principal variances, minor / major: 1 round, near 0 long"),
    ("centre_offset", "distance (m) from the place to the end points' centroid: off-centre in its space"),
    ("narrowest_chord", "min over directions of range + opposite range (m): a door's or corridor's width"),
    ("chord_across_narrowest", "range + opposite range (m) perpendicular to the narrowest chord"),
    ("widest_chord", "max over directions of range + opposite range (m): the longest line of sight"),
    ("jumps", f"neighbouring rays whose ranges differ by more than {JUMP} m: openings and edges"),
    ("openness", "share of rays that end in unknown space or at max range: not closed by an obstacle"),
)
FEATURE_NAMES: tuple[str, ...] = tuple(name for name, _ in FEATURES)


def scan_features(scan: Scan) -> np.ndarray:
    """[N, F] float64 feature rows of ``scan`` (columns: :data:`FEATURE_NAMES`)."""
    r = scan.ranges
    num_rays = scan.num_rays
    if num_rays % 4 or num_rays < 2 * HARMONICS.stop:
        raise ScanError(f"features need a multiple of 4 rays, at least {2 * HARMONICS.stop + 2}; got {num_rays}")
    spectrum = np.abs(np.fft.rfft(r, axis=1))[:, HARMONICS.start : HARMONICS.stop] * (2 / num_rays)
    angles = 2 * np.pi * np.arange(num_rays) / num_rays
    points = np.stack([r * np.cos(angles), r * np.sin(angles)], axis=-1)  # [N, R, 2]
    following = np.roll(r, -1, axis=1)
    area = 0.5 * np.sin(2 * np.pi / num_rays) * (r * following).sum(axis=1)
    perimeter = np.linalg.norm(points - np.roll(points, -1, axis=1), axis=-1).sum(axis=1)
    centroid = points.mean(axis=1)
    spread = points - centroid[:, None]
    covariance = np.einsum("nri,nrj->nij", spread, spread) / num_rays
    variances = np.linalg.eigvalsh(covariance)  # ascending
    chords = r[:, : num_rays // 2] + r[:, num_rays // 2 :]  # [N, R/2]: direction i and i + 180 deg
    narrowest = chords.argmin(axis=1)
    across = np.take_along_axis(chords, ((narrowest + num_rays // 4) % (num_rays // 2))[:, None], axis=1)[:, 0]
    columns = [
        *spectrum.T,
        *np.quantile(r, QUANTILES, axis=1),
        r.mean(axis=1),
        r.std(axis=1),
        r.min(axis=1),
        area,
        4 * np.pi * area / np.maximum(perimeter, 1e-9) ** 2,
        np.sqrt(np.maximum(variances[:, 0], 0) / np.maximum(variances[:, 1], 1e-12)),
        np.linalg.norm(centroid, axis=1),
        chords.min(axis=1),
        across,
        chords.max(axis=1),
        (np.abs(r - following) > JUMP).sum(axis=1),
        (scan.ends != RayEnd.OCCUPIED).mean(axis=1),
    ]
    return np.stack(columns, axis=1).astype(np.float64)
