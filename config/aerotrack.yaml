# ROS 2 parameters file for the AeroTrack node (node name `aerotrack`); every tunable parameter.
#   .venv/bin/aerotrack-node --ros-args --params-file config/aerotrack.yaml -p query:="car, person"
#   .venv/bin/aerotrack-replay IN.mcap --output OUT.mcap --ytvis R.json --params-file config/aerotrack.yaml
# Nested keys are flattened by ROS into dotted names (recognizer.backend, lia.gamma, ...); the same names
# work as -p name:=value on every CLI and as keys of aerotrack_ros.pipeline.build_pipeline(...).
# Table behind this file: aerotrack_ros/params/ (test/test_config.py keeps the two equal).
# The key /** applies the section to the node whatever its name and namespace (-r __ns:=/uav1).
/**:
  ros__parameters:
    query: ""                                 # comma-separated phrases, e.g. 'car, red truck, person'
    keyframe_interval: 25                     # Δ: frames between Recognizer runs (segment length)
    image_topic: camera/image_raw             # input images (Image, or CompressedImage on .../compressed); relative
    image_transport: auto                     # auto (by topic name / advertised or recorded type) | raw | compressed (reads <image_topic>/compressed)
    query_topic: ~/query                      # std_msgs/String query input (~ = the node's name)
    publish_overlay: true                     # publish ~/overlay (rgb8)
    overlay_max_rate: 5.0                     # overlay rate limit, Hz (~/overlay and ~/overlay/compressed)
    overlay_jpeg_quality: 80                  # JPEG quality of ~/overlay/compressed (1-100)
    annotations_simplify_px: 0.5              # ~/annotations outlines: max px off the exact outline (0 = exact)
    camera_info_topic: camera/camera_info     # CameraInfo input, re-published as ~/camera_info re-stamped ('' = none)
    queue_size: 8                             # frames waiting for processing; beyond it the oldest is dropped (counted)
    auto_start: true                          # configure and activate on start-up
    diagnostics_period: 1.0                   # seconds between /diagnostics messages
    max_image_pixels: 16777216                # images above this many pixels are rejected before decoding
    no_image_warn_s: 5.0                      # WARN when no image arrived for this long (0 = never)
    stamp_jump_s: 1.0                         # a stamp this much older than the previous one starts a new stream
    hardware_id: ""                           # diagnostics hardware_id ('' = the node's fully qualified name)
    recognizer:
      backend: detections                     # detections | grounding_dino | owlv2 | sam3 | yolo_world
      preset: ""                              # apply the paper's per-category row (person, car, truck, ...); explicit values win
      score_threshold: 0.25                   # confidence filter
      nms_iou: 0.25                           # spatial de-duplication: box NMS IoU
      max_detections: 80                      # candidates kept by score before the budget
      budget: 60                              # target budget N: prompts handed to the Segmenter
      max_latency_frames: 25                  # a Recognizer result later than this many frames is discarded
      timeout_s: 30.0                         # a Recognizer call running longer is abandoned (keyframe failed; 0 = no limit)
      model: ""                               # local path or hub id of the Recognizer model ('' = the backend's own)
      threaded: auto                          # auto | true | false: Recognizer in a worker thread (auto: node always, replay for models)
      detections_topic: detections            # backend detections: vision_msgs/Detection2DArray or aerotrack_msgs/DetectionArray
      wait_s: 0.5                             # backend detections: how long a keyframe waits for its detections (node; replay uses 0)
      max_stamps: 512                         # backend detections: detection stamps kept (bounded memory)
      stamp_tolerance_s: 0.0                  # backend detections: detections stamped within this of an image match it (0 = exact)
      class_names: []                         # backend detections: class id i (0-based, e.g. isaac_ros "2") -> class_names[i]
      label_info_topic: ""                    # backend detections: vision_msgs/LabelInfo class map, transient-local; wins ('' = none)
      label_aliases: ""                       # backend detections: detector label -> query phrase, e.g. "car:vehicle, truck:vehicle"
    segmenter:
      backend: flow                           # flow (embedded CPU default) | sam2 | sam3
      model: ""                               # local path or hub id of the Segmenter model ('' = the backend's own)
      # segmenter.<field>: the flow back-end's fields (FlowSegmenterConfig, aerotrack_ros/backends/flow_state.py)
    lia:
      enabled: true                           # false = the paper's w/o-LIA ablation (a fresh id per segment and local id)
      tau_life: 0.1                           # min association score S (after lost decay) to match a track
      gamma: 2.5                              # centre gate: distance <= max(1, gamma * sqrt(max box area))
      rho_min: 0.3                            # area(box) / area(track box) gate, lower end
      rho_max: 4.5                            # area(box) / area(track box) gate, upper end
      t_lost: 1                               # segments a lost track stays matchable before it expires
      max_mask_area_ratio: 0.4                # ValidBBox: a mask or box above this share of H*W is invalid
      lost_decay: 0.03                        # score decay per missed segment of a lost track
      active_bonus: 0.02                      # ranking bonus of active tracks (not used for the threshold)
      method: lia                             # lia (paper) | iou_first (Grounded-SAM-2 rule) | greedy_iou (ByteTrack-style) baselines
      camera_motion: false                    # warp the bank by the estimated camera motion before gating (beyond the paper)
      motion_model: false                     # constant-velocity Kalman prediction of lost tracks, gates widen (beyond the paper)
      motion_process_noise: 0.5               # motion model: acceleration std, px/frame^2
      motion_measurement_noise: 2.0           # motion model: box-centre measurement std, px
      gate_growth: 0.5                        # motion model: centre gate x (1 + gate_growth * missed segments) for lost tracks
      profile: paper                          # paper (the paper's exact LIA) | uav (+ robust camera motion and motion model); lia.camera_motion / lia.motion_model set to true win (uav without one of them: lia.profile paper with the other set to true)
    # QoS: rclpy's standard qos_overrides (start-up only), e.g.
    # qos_overrides: {/camera/image_raw: {subscription: {reliability: reliable, depth: 50}}}
    # image_qos / output_qos: deprecated (a value other than these defaults WARNs, naming the replacement)
    image_qos:
      reliability: best_effort                # best_effort (sensor data) | reliable
      depth: 5                                # image subscription queue depth
    output_qos:
      reliability: reliable                   # reliability of the published topics
      depth: 10                               # depth of the published topics
    geo:                                      # geo-referenced tracks (~/tracks/geo, ~/tracks/geojson; docs/node.md)
      fix_topic: ""                           # sensor_msgs/NavSatFix (e.g. /mavros/global_position/global); '' = no geo output
      attitude_topic: ""                      # vehicle attitude in ENU: sensor_msgs/Imu or geometry_msgs/PoseStamped (e.g. /mavros/imu/data)
      gimbal_topic: ""                        # geometry_msgs/QuaternionStamped: camera body (x = optical axis) in ENU; replaces attitude + mount
      mount_rpy: [0.0, 90.0, 0.0]             # camera body in the vehicle body (FLU), roll pitch yaw degrees; [0, 90, 0] = nadir
      ground_altitude: 0.0                    # ground altitude in the fix's datum (WGS84 ellipsoid), m
      range_topic: ""                         # sensor_msgs/Range: height above ground directly (replaces ground_altitude)
      pose_tolerance_s: 0.2                   # pose samples count only within this many seconds of the image stamp
      contact: centroid                       # centroid (mask, vehicles from above) | bottom_centre (box, upright objects)
      pixel_sigma_px: 2.0                     # contact point standard error, px (covariance)
      attitude_sigma_deg: 1.0                 # camera attitude standard error per axis, degrees (covariance)
      height_sigma_m: 0.5                     # height above ground standard error, m (covariance)
      velocity_window_s: 1.0                  # ground velocity: least squares over this much track history, s
