#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Plot one `rise sfm` run from the CSVs written beside the plot.

Usage: plot_sfm.py VIEWS.csv POINTS.csv OUT.svg|OUT.png

Per view: 3-D points so far, RMS reprojection error, RISE update time
(unregistered views hollow). Top view: camera centres in input order and the
points, seen along "up" = minus the mean of the cameras' down axes (cameras
are held upright), across the mean viewing direction (or, when the cameras
look inward as on an object ring, the spread of the centres).
`rise sfm --plot` calls this; it needs matplotlib and numpy.
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def main(argv):
    if len(argv) != 4:
        sys.stderr.write(__doc__)
        return 2
    views = list(csv.DictReader(open(argv[1], newline="")))
    points = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in csv.DictReader(open(argv[2], newline=""))])
    if not views:
        sys.stderr.write("plot_sfm.py: %s has no views\n" % argv[1])
        return 1
    v = np.array([int(r["view"]) for r in views])
    reg = np.array([r["registered"] == "1" for r in views])
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    for ax, key, title in ((axes[0, 0], "points", "3-D points so far"), (axes[0, 1], "rms_px", "RMS reprojection error (px)"),
                           (axes[1, 0], "update_time_s", "RISE update time (s)")):
        y = np.array([float(r[key]) for r in views])
        ax.plot(v[reg], y[reg], "o-", ms=3, color="tab:blue")
        if (~reg).any():
            ax.plot(v[~reg], y[~reg], "o", mfc="none", color="tab:red", label="not registered")
            ax.legend()
        ax.set_xlabel("view")
        ax.set_title(title)
    ax = axes[1, 1]
    cam = np.array([[float(r[k]) for k in ("cx", "cy", "cz")] for r in views if r["registered"] == "1"])
    down = np.array([[float(r[k]) for k in ("dx", "dy", "dz")] for r in views if r["registered"] == "1"])
    ahead = np.array([[float(r[k]) for k in ("fx", "fy", "fz")] for r in views if r["registered"] == "1"])
    if len(cam):
        up = unit(-down.mean(axis=0))
        a = ahead.mean(axis=0)
        a = a - a.dot(up) * up
        if np.linalg.norm(a) < 0.3:  # cameras looking inward: take the centres' spread instead
            c = cam - cam.mean(axis=0)
            c = c - np.outer(c.dot(up), up)
            a = np.linalg.svd(c, full_matrices=False)[2][0] if len(cam) > 1 else np.cross(up, [1.0, 0.0, 0.0])
        e1 = unit(a - a.dot(up) * up)
        e2 = np.cross(up, e1)
        if len(points):
            keep = points[:: max(1, len(points) // 20000)]
            ax.plot(keep.dot(e2), keep.dot(e1), ",", color="0.5", alpha=0.5)
        ax.plot(cam.dot(e2), cam.dot(e1), "o-", ms=3, color="tab:red", label="cameras")
        ax.plot(cam[:1].dot(e2), cam[:1].dot(e1), "s", ms=6, color="tab:green", label="first")
        # The cloud can reach far beyond the cameras: frame the cameras and most points.
        if len(points):
            lo = np.minimum(np.percentile(keep.dot(e2), 2), cam.dot(e2).min())
            hi = np.maximum(np.percentile(keep.dot(e2), 98), cam.dot(e2).max())
            lo1 = np.minimum(np.percentile(keep.dot(e1), 2), cam.dot(e1).min())
            hi1 = np.maximum(np.percentile(keep.dot(e1), 98), cam.dot(e1).max())
            pad = 0.05 * max(hi - lo, hi1 - lo1, 1e-9)
            ax.set_xlim(lo - pad, hi + pad)
            ax.set_ylim(lo1 - pad, hi1 + pad)
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend()
    ax.set_title("top view: cameras and points")
    fig.tight_layout()
    fig.savefig(argv[3])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
