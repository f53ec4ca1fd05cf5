# Track lifecycle of one processed input image: every active and lost track of the LIA bank, and the
# tracks that ended on it (once), in ascending global_id.

std_msgs/Header header   # stamp and frame_id of the image described
uint32 frame_index       # 0-based index of the frame in the input stream (InstanceArray.frame_index)
uint32 segment_index     # index of the Segmenter segment
Track[] tracks
