# Place classifier (topo_spn.classifier): `topo-spn train --method place_classifier` and
# `topo-spn eval --classifier`. Layout as config/training/template.yaml: `data` (how raw
# labels become classes) and `model` (topo_spn.classifier.model.ClassifierConfig; unknown
# keys are errors). The defaults were chosen across COLD's buildings (topo_spn.classifier.compare).
data:
  categories: thesis4        # DW, CR, 1PO, 2PO (+ MPO, PRO); everything else UN
  drop_unknown: false        # UN kept as a class: the classifier must be able to say "none of these"
model:
  kind: mlp                  # or logistic
  hidden: 32
  layers: 2
  epochs: 300                # full-batch Adam
  learning_rate: 0.01
  weight_decay: 0.03
  scales: [0.8, 0.9, 1.0, 1.1, 1.25]   # scale augmentation: buildings differ in room sizes (wider: README)
  calibration_folds: 3       # floor folds of the temperature fit
  min_likelihood: 0.001      # floor of every likelihood: no scan rules a category out
  seed: 0
  scan:
    num_rays: 72             # a multiple of 4
    max_range: 8.0           # m
    unknown_depth: 0.1       # m of unknown in a row that ends a ray
    step_fraction: 0.5       # ray-march step in grid cells
