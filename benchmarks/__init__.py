"""The benchmark: the paper's Table 1 and the interactive loop, against a plain baseline.

Run from the checkout (it is not installed with the application)::

    python -m benchmarks --sizes maple dove 240000 --repeats 3 --out docs/performance.md

For each dataset (the paper-sized demos ``maple`` 65,537 and ``dove`` 239,700,
``steel`` 495,000 with ``--large``; a number means a clustered stand-in of
that size) it times, as medians over ``--repeats`` runs in one process:

- the stages of Table 1 (features, graph with k = 10, solve of 3 constraints)
  with nnz(A), iterations and peak memory, and the same stages of
  ``baseline`` (the paper's algorithm done plainly) with the ratio;
- the interactive loop: first preview after a stroke, re-solve after adding a
  stroke (warm start), a change of an edit value, a graph rebuild for a new
  alpha, and the start settings the solver was tuned over (``starts``);
- ``propagate`` from file to edited file, ours and the baseline's, each in a
  fresh process (wall time and that process's peak RSS);
- kNN backends (recall against the exact lists, graph health) and solvers
  (iterations, time, error against a solution converged to 1e-10).

Every time is printed next to the error of its result against that tightly
converged solution. A demo that cannot be built falls back to the stand-in
of the same size, and the table says which data was used.

Modules: ``data`` (datasets, strokes), ``memory`` (peak RSS), ``timing``
(repeated measurements, previews scored), ``starts``, ``runs`` (everything
measured), ``report`` (the Markdown tables), ``baseline``.
"""
