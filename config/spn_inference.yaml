# Default parameters of the spn_inference node:
#   spn_inference --ros-args --params-file config/spn_inference.yaml -p model_path:=model.tspn
/**/spn_inference:
  ros__parameters:
    autostart: true                # false: wait for a lifecycle manager (configure, activate)
    model_path: ""                 # written by `topo-spn train`
    method: template               # template or place_grid
    partitions: 40                 # K
    seed: 0
    topo_map_topic: topo_map
    semantic_map_topic: semantic_map
    novelty_topic: novelty
    markers_topic: semantic_map/markers
    publish_markers: true
    abandon_superseded: true       # stop on a map once a newer one waits (never twice in a row)
    torch_threads: 1
    diagnostics_period: 1.0
    max_places: 100000             # larger maps are refused
    max_degree: 32                 # maps with a place of more neighbours are refused (a star)
