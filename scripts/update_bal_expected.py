#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Regenerates tests/solve/bal_expected.json: final costs of dogleg, lm and
ceres-lm (pseudo-Huber b = 1 px, 2 threads, default options) on each staged BAL
problem, as `rise bal --report` prints them. Run from the repository root
after building: scripts/update_bal_expected.py build/release/apps/rise"""
import json, os, platform, subprocess, sys, tempfile

FILES = [
    "bal/gtsam/dubrovnik-3-7-pre.txt",
    "bal/ladybug/bal-ladybug-problem-49-7776-pre-shrink-1800.txt",
    "bal/ladybug/problem-49-7776-pre.txt.bz2",
    "bal/trafalgar/problem-21-11315-pre.txt.bz2",
    "bal/ladybug/problem-73-11032-pre.txt",
    "bal/dubrovnik/problem-16-22106-pre.txt.bz2",
]
SOLVERS = ["dogleg", "lm", "ceres-lm"]

def main():
    rise = sys.argv[1]
    data = os.environ.get("RISE_DATASETS", os.path.join("..", "shared", "datasets"))
    out = {"generated_by": "scripts/update_bal_expected.py " + rise,
           "command": "rise bal FILE --solver S --loss pseudo-huber --loss-scale 1 --threads 2",
           "machine": platform.platform(), "problems": {}}
    for f in FILES:
        entry = {}
        for s in SOLVERS:
            with tempfile.TemporaryDirectory() as tmp:
                rep = os.path.join(tmp, "r.json")
                subprocess.run([rise, "bal", os.path.join(data, f), "--solver", s, "--loss", "pseudo-huber",
                                "--loss-scale", "1", "--threads", "2", "--quiet", "--report", rep], check=True)
                r = json.load(open(rep))
                entry[s] = {"final_cost": r["final_cost"], "iterations": r["iterations"],
                            "termination": r["termination"]}
        out["problems"][f] = entry
        print(f, {s: entry[s]["final_cost"] for s in SOLVERS}, flush=True)
    with open("tests/solve/bal_expected.json", "w") as fh:
        json.dump(out, fh, indent=2)
        fh.write("\n")

if __name__ == "__main__":
    main()
