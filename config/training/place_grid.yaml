# Place-grid method (thesis 4.2 and 5): `topo-spn train --method place_grid` and `topo-spn report`.
# Layout as config/training/template.yaml: `data` (how raw maps become training maps) and
# `model` (topo_spn.models.place_grid.model.PlaceGridConfig; unknown keys are errors).
data:
  categories: thesis4        # the thesis' 4 classes: DW, CR, 1PO, 2PO (+ MPO, PRO); others UN
  drop_unknown: true         # UN places are dropped, so their cells are empty (the unknown value)
model:
  grid:                      # thesis 5.2: 15 rows (along y) x 10 columns (along x) at 1.5 m
    rows: 15
    cols: 10
    resolution: 1.5
  # Random decomposition (thesis 3.1.4) over the 150 cells. Chosen on held-out Stockholm
  # floors among depth 2-5, 2-8 decompositions, 4-10 sums: ~40 training maps make a larger
  # SPN memorise its training floors (validation log S per map -154 vs -136 for this one).
  structure:
    depth: 3
    num_decompositions: 4
    num_subsets: 2
    num_sums: 4
    num_input_mixtures: 3
    seed: 0
  fit:
    method: soft_em          # also: hard_em (Poon & Domingos, thesis 3.1.3), adam
    epochs: 30
    smoothing: 1.0           # EM pseudo-count: the main guard against memorising the floors
    batch_size: 256
  orientations: 1            # k of the rotation-invariant SPN (thesis 4.2.2); 8 = every 45 degrees
  combine: max               # root over orientations: max (thesis) or mixture
  unknown: UN
