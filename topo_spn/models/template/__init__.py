"""The template method (thesis §4.3): template SPNs trained on the category assignments of
template occurrences in partitions of labelled maps (:mod:`.data`), combined per map into an
instance SPN over K partitions (:mod:`.instance_spn`, with :mod:`.pattern_memo` remembering
answers across queries) and into map-wide beliefs by loopy BP with the template SPNs as
factors (:mod:`.map_beliefs`, :mod:`.factor`, :mod:`.factor_weights`); :mod:`.model` trains
and answers, :mod:`.config` holds its settings, :mod:`.file` its model file and
:mod:`.method` its registry entry (:mod:`topo_spn.models.registry`)."""
