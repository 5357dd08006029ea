# One motion-capture frame: the labelled positions of the reflective markers
# on the trunk's top cap. Published on `mocap/markers` by `fem_sim` or a mocap
# driver adapter; consumed by `mocap_state`.

# stamp: capture time of the frame (not arrival time).
# frame_id: the mocap frame (default `mocap`), REP 103: z up.
std_msgs/Header header

# Marker labels, one per marker, unique within a frame (e.g. "cap_0" .. "cap_4").
string[] labels

# Marker positions in header.frame_id, m; same length and order as labels.
# An occluded marker has visible[i] = false and a NaN position.
geometry_msgs/Point[] positions

# Marker seen in this frame; same length as labels.
bool[] visible
