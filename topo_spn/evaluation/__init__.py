"""Evaluation of the template method against baselines on held-out maps (docs/design.md §8):
data and splits, query protocols, metrics, the runner and the printed/JSON report."""
