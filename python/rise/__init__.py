# SPDX-License-Identifier: BSD-3-Clause
"""rise: robust incremental least squares (RISE, Rosen, Kaess and Leonard,
ICRA 2012) for bundle adjustment and pose graphs.

    import rise
    bal = rise.read_bal("problem-49-7776-pre.txt.bz2")
    problem, cameras, points = rise.bal_problem(bal, loss="pseudo-huber", scale=1.0)
    summary = rise.solve(problem, method="dogleg", threads=2)
    print(summary.final_cost, summary.termination)

Problems live in C++ (the _rise extension); arrays cross the boundary as
numpy copies when read or set, never per iteration.
"""
from ._rise import *  # noqa: F401,F403
from ._rise import __doc__ as _extension_doc  # noqa: F401
