# All instances of one processed input image.

std_msgs/Header header   # stamp and frame_id of the image described
uint32 image_height
uint32 image_width
uint32 segment_index     # index of the Segmenter segment (reset every keyframe_interval frames)
bool keyframe            # true if the Recognizer ran on this frame
uint32 frame_index       # 0-based index of the frame in the input stream
Instance[] instances
