"""The place-grid method (thesis §4.2): every map projected onto one fixed grid of cells
(:mod:`.projection`), one SPN over the cells, optionally rotation-invariant over k
orientations (:mod:`.rotation`); :mod:`.model` trains and answers (settings and model file
included), :mod:`.method` is its registry entry (:mod:`topo_spn.models.registry`) and
:mod:`.baselines` are the grid-completion baselines its SPN is measured against."""
