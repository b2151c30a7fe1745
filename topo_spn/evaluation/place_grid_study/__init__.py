"""The thesis' place-grid experiments (section 5) behind ``topo-spn report``: floor-wise
cross-validation of the place-grid SPN (:mod:`.experiment`) on the queries of
:mod:`.tasks` (grid occlusions, hidden places, class swaps), written out as the thesis'
figures (drawn by :mod:`topo_spn.viz.place_grid_figures`), JSON and a Markdown summary
(:mod:`.output`). Swaps and metrics are the evaluation's (:mod:`topo_spn.graph.swap`,
:mod:`topo_spn.evaluation.metrics`)."""
