# Default parameters of the topo_mapper node:
#   topo_mapper --ros-args --params-file config/topo_mapper.yaml
# (`/**/topo_mapper` also matches the node under a namespace.)
/**/topo_mapper:
  ros__parameters:
    map_topic: map
    pose_topic: amcl_pose
    odom_topic: ""                 # optional nav_msgs/Odometry input
    evidence_topic: place_evidence
    rooms_topic: rooms
    topo_map_topic: topo_map
    markers_topic: topo_map/markers
    map_frame: map
    category_set: thesis4          # thesis4 (DW, CR, 1PO, 2PO) or cold10
    label_visited_from_rooms: false
    place_separation: 1.0          # d_n (m)
    window_size: 8.0               # m
    sensor_range: 4.0              # m
    gibbs_sweeps: 100
    seed: 0
    min_update_distance: 0.5       # m: a pose this far from the last mapped one is mapped (as offline)
    publish_markers: true
    min_resolution: 0.005          # m per cell: finer grids are refused
    max_resolution: 1.0
    max_grid_cells: 400000000      # 20,000 x 20,000
    max_coordinate: 1000000.0      # m: grid origins, extents and poses
    diagnostics_period: 1.0
    autostart: true                # false: wait for a lifecycle manager (configure, activate)
