# The geo-referenced tracks of one processed image: every visible track whose contact point meets the
# ground. Frames without a pose within geo.pose_tolerance_s get no message (counted on /diagnostics).

std_msgs/Header header   # stamp and frame_id of the image described
uint32 frame_index       # InstanceArray.frame_index

# The camera at the image stamp (interpolated from the fix and attitude inputs)
float64 camera_latitude
float64 camera_longitude
float64 camera_altitude  # metres above the WGS84 ellipsoid
float64 height_above_ground
float64 ground_altitude  # metres above the WGS84 ellipsoid: the flat ground the tracks lie on

GeoTrack[] tracks
