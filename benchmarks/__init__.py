"""The benchmark and ablation harness (``dtapp bench``): the paper's Sec. 5 experiments as data.

- :mod:`.spec`: experiments and ablations as TOML (``experiments/``, ``ablations/``, the shared
  ``variants.toml``): a variant is a named set of :class:`~dtapp.config.PlanConfig` values;
- :mod:`.worker`: one run in its own process (generate, plan, validate, measure);
- :mod:`.harness`: the run matrix on a local pool or a Dask cluster, resumable;
- :mod:`.report`: ``summary.md`` in the paper's table layout and the plots.

The ``bench_*.py`` scripts beside them measure single parts (kernels, leg search, solver).
"""
