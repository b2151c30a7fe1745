"""Evaluation of the methods on held-out maps (docs/design.md §8): data and splits, query
protocols, metrics, the runner and the printed/JSON output of ``topo-spn eval``; the
classifier-evidence protocol; and the thesis' place-grid experiments behind
``topo-spn report`` (:mod:`.place_grid_study`)."""
