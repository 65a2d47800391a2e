"""The multi-agent layer: DTAPP-IICR (:mod:`~dtapp.solve.iicr`, the paper's Alg. 3) and the
PP baseline (:mod:`~dtapp.solve.pp`), built from the run's state, the planning order, the LNS
repair and its conflict bookkeeping, the flowtime improvement, and each UAV's roundtrip
composed from single-agent legs (:mod:`~dtapp.solve.roundtrip`)."""
