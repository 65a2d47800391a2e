"""What travels between :class:`~dtapp.kernels.sfipp.CompiledSearch` and the search kernels.

Scalars, tables and results go in two small vectors per call (fewer ndarray arguments, less
launch overhead): ``ints`` holds the parameters, the results (written by the kernel), the
pruning table of Algorithm 2 as one 26-bit move mask per sector, the passability masks and
the exempt voxels; ``floats`` the parameters and the move durations. This module names
their slots and the kernel's status codes.
"""

MAX_LANDMARKS = 16
"""Landmark distance fields a search can use (see :mod:`dtapp.search.landmarks`)."""

(
    I_NX, I_NY, I_NZ, I_NEX, I_BASE, I_START, I_START_STATE, I_GOAL, I_POLICY,
    I_HEUR, I_GEN, I_CAP, I_HCAP, I_MAXEXP, I_ON_GROUND, I_SELF, I_STAMP, I_NMARK,
    I_SCAP, I_NLM, I_NBLK, I_NDIR, I_MCLO, I_NMC, I_BCONS, I_NCROWS,
) = range(26)  # fmt: skip
"""``I_NDIR .. I_NCROWS``: the constraint table (:mod:`dtapp.kernels.sfipp_constraints`): its
directory rows, first move row, move rows, the state of row 0 and the row count."""
I_OUT = 26
"""Results: status, expanded, generated, path length, pruned by deadline/endurance,
conflicts of the path, last stamp used (offsets ``O_*``)."""
O_STATUS, O_EXPANDED, O_GENERATED, O_PATHLEN, O_DEADLINE, O_ENDURANCE = range(6)
O_CONFLICTS, O_STAMP = 6, 7
O_LEN = 8
I_KEEP = I_OUT + O_LEN  # 27 sectors
I_NEED = I_KEEP + 27  # 26 moves
I_EXEMPT = I_NEED + 26  # n_ex voxels

(
    F_DEPART, F_VS, F_SPEED, F_DMIN, F_DEADLINE, F_ENDURANCE, F_BUDGET, F_CA, F_CB,
    F_HORIZON, F_GOAL_WAIT, F_RADIUS,
) = range(12)  # fmt: skip
F_PR = 12  # traffic grid: cell, bucket, slot mask, reach of the others, safety buffer
F_WEIGHT = 17  # heuristic weight of the search order (the limits use the plain heuristic)
F_LATE = 18  # late entries into voxels this near the goal (metres; 0: none)
F_DUR = 24  # 26 move durations
F_LM_MARGIN = F_DUR + 26  # taken off the landmark bound
F_LM = F_LM_MARGIN + 1  # the goal's distance from each landmark (dtapp.search.landmarks)
F_LAZY_ROW = F_LM + MAX_LANDMARKS  # the row that derives LAZY values (-1: none)
F_LAZY_K = F_LAZY_ROW + 1  # and its k (kernels.distance_field.FieldBuilder.settled_towards)
F_LEN = F_LAZY_K + 1

LAZY = -3.0
"""A landmark row's value left to derive (a goal row written only where it is exact,
:meth:`dtapp.kernels.distance_field.FieldBuilder.settled_towards`): its readers compute
``max(0, k - guide)`` there from the row ``F_LAZY_ROW`` and ``k`` ``F_LAZY_K`` name."""

POLICY_FALLBACK, POLICY_DEFER, POLICY_PARTIAL = 0, 1, 2
"""Algorithm 2's policies for the pruned neighbours (see :mod:`dtapp.search.sfipp_reference`)."""

EXHAUSTED, FOUND, FULL_NODES, FULL_HEAP, FULL_SLOTS, BUDGET = 0, 1, 2, 3, 4, 5
"""Kernel status: searching (at the end: nothing left open), goal reached, a pool or the heap
full (the caller doubles it and searches again), expansion budget spent."""

INDEX_LIMIT = (1 << 31) - 1
"""Taichi indexes ndarrays with i32: every pool and table stays below this."""
