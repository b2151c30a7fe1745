"""Models of semantic topological maps, one package per method: :mod:`.template`, the
template method; :mod:`.place_grid`, the place-grid method; :mod:`.baselines`, the simple
methods they are measured against. Beside them is what every method shares: the registry
of methods (:mod:`.registry`), loading a model file of any of them (:mod:`.loading`), a
map's evidence (:mod:`.map_evidence`), the novelty score (:mod:`.novelty`), abandoning
superseded work (:mod:`.superseded`) and the errors' base (:mod:`.errors`)."""
