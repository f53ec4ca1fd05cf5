# One visible track on the ground: where its ground contact point is (WGS84), how sure, how fast.
# The contact point (geo.contact: mask centroid or box bottom-centre) is cast through the calibrated
# camera onto the flat ground below the vehicle (height above ground from the fix and
# geo.ground_altitude, or a Range).

uint32 global_id         # LIA global id (Instance.global_id, Track.global_id)
string label             # query phrase
float32 score            # recognizer confidence of its instance

float64 latitude         # degrees, WGS84 (+ north)
float64 longitude        # degrees, WGS84 (+ east)
float64 altitude         # metres above the WGS84 ellipsoid (the ground's, as NavSatFix.altitude)

# Position covariance in m², ENU (east, north, up), row-major, as sensor_msgs/NavSatFix: first order
# from the pixel error (geo.pixel_sigma_px), the attitude error (geo.attitude_sigma_deg), the height
# error (geo.height_sigma_m) and the fix's own covariance when it reports one.
float64[9] position_covariance

# Ground velocity in m/s, ENU, least squares over the last geo.velocity_window_s of this id's history;
# NaN with velocity_valid false until the history spans 0.2 s.
float64 velocity_east
float64 velocity_north
bool velocity_valid

float32 u                # contact point, pixels (pixel centres at integer coordinates, as CameraInfo K)
float32 v
float32 range            # slant range camera → contact point, metres
