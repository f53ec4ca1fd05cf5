# One tracked instance in one frame (AeroTrack: Segmenter mask + LIA global id).

uint8 STATE_NEW=0      # first frame this global id is seen
uint8 STATE_ACTIVE=1   # matched in the current segment
uint8 STATE_LOST=2     # not matched for up to lia.t_lost segments

uint32 global_id       # LIA global id, >= 1 (label image pixel value)
string label           # query phrase the instance was recognised as
float32 score          # recognizer confidence in [0, 1]

# Bounding box of the mask in pixels, (x1, y1) top-left, (x2, y2) bottom-right.
float32 x1
float32 y1
float32 x2
float32 y2

uint8 state            # one of STATE_*
uint32 frames_seen     # frames in which this global id had a valid mask so far

# Mask as COCO compressed RLE (pycocotools "counts" string, column-major).
uint32 mask_height
uint32 mask_width
string mask_counts
