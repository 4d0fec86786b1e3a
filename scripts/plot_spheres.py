#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Plot `rise spheres --csv` results: objective and time per method.

Usage: plot_spheres.py RESULTS.csv OUT.svg|OUT.png

Left: the final objective S of every instance that did not fail (log scale,
one box per method, each instance a dot). Right: the solve times. Failed
(early-terminated) and interrupted (k_max) counts are in the axis labels.
`rise spheres --plot` calls this; it needs python3 with matplotlib.
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

NAMES = {"dogleg": "Dog-Leg", "gn": "Gauss-Newton", "lm": "Lev.-Marq.", "rise": "RISE", "isam": "iSAM"}


def main(argv):
    if len(argv) != 3:
        sys.stderr.write(__doc__)
        return 2
    rows = list(csv.DictReader(open(argv[1], newline="")))
    methods = []
    for r in rows:
        if r["method"] not in methods:
            methods.append(r["method"])
    objective, time, labels = [], [], []
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        ok = [r for r in mine if r["failed"] == "0"]
        objective.append([float(r["objective"]) for r in ok])
        time.append([float(r["time_s"]) for r in ok])
        failed = len(mine) - len(ok)
        interrupted = sum(r["interrupted"] == "1" for r in mine)
        label = NAMES.get(m, m)
        if failed:
            label += "\n%d failed" % failed
        if interrupted:
            label += "\n%d at k_max" % interrupted
        labels.append(label)
    instances = len({r["instance"] for r in rows})
    fig, (ax_s, ax_t) = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, data, title, log in ((ax_s, objective, "final objective S", True), (ax_t, time, "time (s)", False)):
        positions = list(range(1, len(methods) + 1))
        present = [(p, d) for p, d in zip(positions, data) if d]
        if present:
            ax.boxplot([d for _, d in present], positions=[p for p, _ in present], widths=0.5, showfliers=False)
            for p, d in present:
                ax.plot([p] * len(d), d, ".", alpha=0.5, color="tab:blue")
        ax.set_xticks(positions)
        ax.set_xticklabels(labels)
        ax.set_xlim(0.5, len(methods) + 0.5)
        if log:
            ax.set_yscale("log")
        ax.set_title(title)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("rise spheres: %d instance%s" % (instances, "" if instances == 1 else "s"))
    fig.tight_layout()
    fig.savefig(argv[2])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
