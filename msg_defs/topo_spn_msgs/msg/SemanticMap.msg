# Beliefs over the place categories of a topological map, from an SPN.
#
# Laid out as arrays, one entry per place (a row of `categories` entries in
# probabilities), in the order of the TopologicalMap's place_ids.

# Header copied from the TopologicalMap it answers.
std_msgs/Header header

# TopologicalMap.revision this answers.
uint64 map_revision

# Category set that probabilities and most_likely refer to, in order.
string[] categories

# Place ids (TopologicalMap.place_ids), one per place and placeholder.
uint32[] place_ids

# Posterior marginals P(category | map evidence): places x categories, row
# after row; each row sums to 1.
float32[] probabilities

# The category of each place in the most probable completion of the whole map
# (MPE), as an index into categories (-1: none); it need not be the argmax of
# the place's own marginal.
int32[] most_likely

# Per-place novelty: -log P(observed category | rest of the map), nats;
# NaN for places without an observed category.
float32[] place_novelty

# log P(observed categories and evidence) under the model, nats.
float64 log_likelihood

# Novelty score of the map in [0, 1]: the fraction of the model's held-in
# training maps that are more typical (per-place likelihood) than this one.
# 0.5 is typical, near 1 is unlike anything the model was trained on.
# Scored on the places with an observed category (soft evidence, e.g. a place
# classifier's, is on another likelihood scale); NaN when no place has one.
float64 novelty

# Method that produced the beliefs: "template" or "place_grid".
string method
