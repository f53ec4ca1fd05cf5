# One global track of the LIA bank in one frame: its lifecycle state and what is known of it.
# States NEW, ACTIVE and LOST have the values of Instance's STATE_* constants.

uint8 STATE_NEW=0        # issued on this frame (its first instance)
uint8 STATE_ACTIVE=1     # matched in the current segment
uint8 STATE_LOST=2       # in the bank, not matched in the current segment; LIA may still match it
uint8 STATE_RECOVERED=3  # matched again on this frame after frames reported LOST (sent once, then ACTIVE)
uint8 STATE_ENDED=4      # dropped by LIA (expired, or a new stream): sent once; the id is never issued again

uint32 global_id         # LIA global id (Instance.global_id)
string label             # query phrase of its last instance
float32 score            # recognizer confidence of its last instance
uint8 state              # one of STATE_*
bool visible             # it has an instance (mask) in this frame's InstanceArray

# Last box in pixels (LIA's reference box: the last valid box; moved with the camera under lia.camera_motion).
float32 x1
float32 y1
float32 x2
float32 y2

uint32 frames_seen           # frames in which this global id had a valid mask so far
uint32 segments_since_seen   # 0 = matched in the current segment; k = last matched k segments ago
uint32 last_seen_frame       # frame_index of its last instance
