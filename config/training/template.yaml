# Template method (thesis 4.3): `topo-spn train` and `topo-spn eval`.
# `data`: how raw-labelled maps become training maps; `model`: topo_spn.models.template.config.
# TemplateConfig (unknown keys are errors).
data:
  categories: thesis4        # the thesis' 4 classes: DW, CR, 1PO, 2PO (+ MPO, PRO); others UN
  drop_unknown: true         # UN places are dropped with their edges, as in the thesis
  # (`topo-spn eval` also evaluates the maps with UN kept and with cold10: see --data)
model:
  # Partitioning order, largest first; leftovers go to the next ones; must end with singleton.
  # isolated: places without neighbours (after dropping UN: mostly doorways of dropped rooms).
  # Also available: star (centre + up to 4 neighbours), pair_of_pairs (12 places: two linked
  # pair_of_threes; on COLD it generalises worse across buildings, see README).
  templates: [isolated, pair_of_threes, three, pair, singleton]
  train_partitions: 10       # partitions of each training map (thesis: 10)
  partitions: 40             # K of the instance SPN (GraphSPN: 5-40)
  attempts: null             # partition attempts at inference, K best kept (null: K)
  # Beliefs (the marginals infer returns): map = loopy BP over the whole map with every
  # template occurrence of every partition a factor (docs/design.md, "Map-wide beliefs");
  # partitions = the instance SPN's own marginals, mixed as `mixing` says.
  beliefs: map
  bp:
    strength: 1.0            # message exponent: 1 = every covered map edge counted once
    clamped_strength: 3.0    # ... up to 3x for a factor whose places are all observed
                             # (both chosen on cross-building splits, see BPSettings)
    soft_strength: 1.0       # ... times this for one whose places all have soft evidence
                             # (< 1 helps clean noise and classifier evidence, hurts corrupted)
    unary_floor: 0.01        # every class keeps >= 1 % prior: classes unseen in training stay possible
    iterations: 30           # parallel updates at most (COLD maps converge in ~6)
    damping: 0.5             # applied once the messages stop converging (see BPSettings)
    tolerance: 0.003         # stop when no log message changes more (see BPSettings)
  # Mixing (beliefs: partitions): prior = the average of the K partitions' own exact marginals (an ensemble);
  # posterior = the instance SPN's exact marginals, each partition weighted by how well it
  # explains the evidence. On COLD the posterior favours partitions that put unknown places
  # in small templates and completes worse (README: evaluation). Likelihood, novelty and the
  # MPE completion are the instance SPN's, exact, either way.
  mixing: prior
  seed: 0
  spn:                       # random decomposition of each template's variables (thesis 3.1.4)
    depth: null              # split down to single variables
    num_decompositions: 3
    num_subsets: 2
    num_sums: null            # null: max(5, number of categories), see SPNShape
    num_input_mixtures: null
  fit:
    method: soft_em          # soft_em, hard_em or adam (on distinct rows with their weights)
    epochs: 100
    smoothing: 0.01          # EM pseudo-count
    learning_rate: 0.05      # adam only
    batch_size: 4096         # EM: rows per E-step chunk; adam: mini-batch (all rows in one: exact weights)
    seed: 0
