# A topological map: places (and placeholders) connected by edges of
# navigation affordance. Published latched (transient-local) like /map.
#
# Laid out as arrays, one entry per place (place_*) or per edge (edge_*), all of
# the same length within each group: a 10,000-place map serialises in well under
# a millisecond, where one message per place took over 100 ms in rclpy.

# Stamp of the newest input used and the frame of place positions (usually "map").
std_msgs/Header header

# Increases by one on every change; consumers use it to skip stale maps.
uint64 revision

# The category set that place_category and place_evidence refer to, in order.
string[] categories

# Stable place ids, unique within one map; edges refer to places by them.
uint32[] place_ids

# Positions in the frame of header.frame_id, metres.
float64[] place_x
float64[] place_y

# 1: a placeholder (not yet visited: a candidate place the robot could go to,
# whose category is to be inferred); 0: a visited place.
uint8[] place_placeholder

# Observed category of each place: an index into categories, -1 when unknown.
int32[] place_category

# Soft evidence (e.g. a place classifier's output): for each place with
# place_has_evidence 1, one likelihood >= 0 per category, row after row
# (places x categories, rows of places without evidence ignored). Both empty
# when no place has evidence.
uint8[] place_has_evidence
float32[] place_evidence

# Undirected edges: place ids of the two ends (a != b) and the cost of
# travelling the edge, metres of path length (>= 0).
uint32[] edge_a
uint32[] edge_b
float32[] edge_cost
