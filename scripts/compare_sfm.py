#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Camera centres of a rise sfm COLMAP text model against a reference, after
the similarity (Umeyama) that best maps one onto the other.

  compare_sfm.py MODEL_DIR --kitti poses.txt      (KITTI: camera-to-world 3x4 per line)
  compare_sfm.py MODEL_DIR --bundler bundle.out   (Bundler v0.3; cameras with f = 0 are skipped)

Images are matched by their order in the sequence (sorted names). Prints the
number of cameras compared, the RMS and maximum centre error, both also as a
percentage of the reference path length (the sum of distances between
consecutive reference centres) and of the reference extent."""
import argparse
import sys

import numpy as np


def read_colmap_centres(model_dir):
    rows = []
    with open(f"{model_dir}/images.txt") as f:
        lines = [l for l in f if not l.startswith("#")]
    for i in range(0, len(lines), 2):
        t = lines[i].split()
        if len(t) < 10:
            continue
        qw, qx, qy, qz, tx, ty, tz = map(float, t[1:8])
        R = quat_to_rot(qw, qx, qy, qz)
        rows.append((t[9], -R.T @ np.array([tx, ty, tz])))
    rows.sort()
    return [name for name, _ in rows], np.array([c for _, c in rows])


def quat_to_rot(w, x, y, z):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def read_kitti(path):
    vals = np.array(open(path).read().split(), dtype=float).reshape(-1, 12)
    return [v.reshape(3, 4)[:, 3] for v in vals]


def read_bundler(path):
    tok = open(path).read().split("\n")
    body = [l for l in tok if not l.startswith("#")]
    n = int(body[0].split()[0])
    centres = []
    for c in range(n):
        f = float(body[1 + 5 * c].split()[0])
        R = np.array([list(map(float, body[2 + 5 * c + r].split())) for r in range(3)])
        t = np.array(list(map(float, body[5 + 5 * c].split())))
        centres.append(None if f == 0.0 else -R.T @ t)
    return centres


def umeyama(src, dst):
    mu_s, mu_d = src.mean(0), dst.mean(0)
    s, d = src - mu_s, dst - mu_d
    U, S, Vt = np.linalg.svd(d.T @ s / len(src))
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1
    R = U @ D @ Vt
    scale = np.trace(np.diag(S) @ D) / (s ** 2).sum(1).mean()
    return scale, R, mu_d - scale * R @ mu_s


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--kitti")
    g.add_argument("--bundler")
    ap.add_argument("--names", help="the sequence's image names in order, comma-separated (default: sorted model names)")
    a = ap.parse_args()
    names, est = read_colmap_centres(a.model)
    ref = read_kitti(a.kitti) if a.kitti else read_bundler(a.bundler)
    order = a.names.split(",") if a.names else None
    pairs = []
    for k, name in enumerate(names):
        idx = order.index(name) if order else k
        if a.kitti:
            idx = int(name.split(".")[0])
        if idx < len(ref) and ref[idx] is not None:
            pairs.append((est[k], ref[idx]))
    if len(pairs) < 3:
        sys.exit("fewer than 3 cameras to compare")
    e = np.array([p[0] for p in pairs])
    r = np.array([p[1] for p in pairs])
    s, R, t = umeyama(e, r)
    aligned = (s * (R @ e.T)).T + t
    err = np.linalg.norm(aligned - r, axis=1)
    path = np.linalg.norm(np.diff(r, axis=0), axis=1).sum()
    extent = np.linalg.norm(r.max(0) - r.min(0))
    rms = np.sqrt((err ** 2).mean())
    print(f"{len(pairs)} cameras; centre error rms {rms:.4g}, max {err.max():.4g} "
          f"(reference units); {100 * rms / path:.3f}% / {100 * err.max() / path:.3f}% of the path length {path:.4g}; "
          f"{100 * rms / extent:.3f}% of the extent {extent:.4g}")


if __name__ == "__main__":
    main()
