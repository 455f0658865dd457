"""The paper's study: its grid of cases (:mod:`~master.study.grid`), the default tasks a
worker runs (:mod:`~master.study.runners`), the workers (:mod:`~master.study.executors`:
serial, a local process pool, a Dask cluster), one writer per study folder
(:mod:`~master.study.lock`), the run over the grid (:mod:`~master.study.run`), the
re-analysis of recorded cases (:mod:`~master.study.reanalyse`) and the convergence and
sensitivity studies (:mod:`~master.study.sensitivity`). The report over a study folder is
:mod:`master.report`, above this package."""
