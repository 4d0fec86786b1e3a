#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Plot one `rise bal` / `rise posegraph` run from the CSV written beside it.

Usage: plot_run.py RUN.csv OUT.svg|OUT.png

Batch runs (columns iteration, cost, gradient_max_norm, ...): cost and
|gradient|_inf per iteration, rejected steps hollow. Online runs (columns
step, camera or pose, cost, time_s, ...): cost after each update (final
batch iterations after the last camera marked) and each update's time.
`rise bal --plot` and `rise posegraph --plot` call this; it needs matplotlib.
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(argv):
    if len(argv) != 3:
        sys.stderr.write(__doc__)
        return 2
    rows = list(csv.DictReader(open(argv[1], newline="")))
    if not rows:
        sys.stderr.write("plot_run.py: %s has no rows\n" % argv[1])
        return 1
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    if "iteration" in rows[0]:
        it = [int(r["iteration"]) for r in rows]
        cost = [float(r["cost"]) for r in rows]
        grad = [float(r["gradient_max_norm"]) for r in rows]
        ok = [r["accepted"] == "1" for r in rows]
        for ax, y, title in ((left, cost, "cost (S / 2)"), (right, grad, "|gradient|_inf")):
            ax.plot(it, y, "-", color="tab:blue", linewidth=1)
            ax.plot([i for i, a in zip(it, ok) if a], [v for v, a in zip(y, ok) if a], "o", color="tab:blue", ms=3)
            ax.plot([i for i, a in zip(it, ok) if not a], [v for v, a in zip(y, ok) if not a], "o", mfc="none",
                    color="tab:red", ms=4, label="rejected")
            ax.set_yscale("log")
            ax.set_xlabel("iteration")
            ax.set_title(title)
        if not all(ok):
            right.legend()
    else:
        item = "camera" if "camera" in rows[0] else "pose"
        step = [int(r["step"]) for r in rows]
        cost = [float(r["cost"]) for r in rows]
        time = [float(r["time_s"]) for r in rows]
        final = [int(r[item]) < 0 for r in rows]
        left.plot(step, cost, "-", color="tab:blue", linewidth=1)
        if any(final):
            left.plot([s for s, f in zip(step, final) if f], [c for c, f in zip(cost, final) if f], ".",
                      color="tab:orange", label="final batch iterations")
            left.legend()
        left.set_yscale("log")
        left.set_xlabel("update (one %s each)" % item)
        left.set_title("cost (S / 2) after each update")
        right.plot(step, time, ".", color="tab:green", ms=3)
        right.set_xlabel("update")
        right.set_ylabel("s")
        right.set_title("update time")
    fig.tight_layout()
    fig.savefig(argv[2])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
