# ROS 2 parameters file for the AeroTrack node (node name `aerotrack`).
#   .venv/bin/aerotrack-node --ros-args --params-file config/aerotrack.yaml -p query:="car, person"
#   .venv/bin/aerotrack-replay IN.mcap --output OUT.mcap --ytvis R.json --params-file config/aerotrack.yaml
# Nested keys are flattened by ROS into dotted names (recognizer.backend, lia.gamma, ...).
# Names and defaults: CONTRACTS.md section 2.
aerotrack:
  ros__parameters:
    query: ""                           # comma-separated phrases, e.g. "car, red truck, person"
    image_topic: /camera/image_raw      # sensor_msgs/Image or CompressedImage input
    keyframe_interval: 25               # Delta: frames between Recognizer runs (segment length)
    recognizer:
      backend: detections               # detections | grounding_dino | owlv2 | sam3 | yolo_world | ...
      detections_topic: /detections     # Detection2DArray / aerotrack_msgs DetectionArray (backend detections)
      model: ""                         # local path or hub id; "" = the backend's own default
      score_threshold: 0.25             # drop candidates scoring below this
      nms_iou: 0.25                     # spatial dedup: suppress boxes overlapping a better one above this IoU
      max_detections: 80                # candidates kept per keyframe before the budget
      budget: 60                        # target budget N of prompts handed to the Segmenter
    segmenter:
      backend: flow                     # flow = embedded CPU default | sam2 | sam3 | ...
      model: ""                         # local path or hub id; "" = the backend's own default
    lia:
      enabled: true                     # false = the paper's w/o-LIA ablation
      tau_life: 0.10                    # min association score S to match a track
      gamma: 2.5                        # centre-distance gate: gamma * sqrt(max box area)
      rho_min: 0.30                     # area(box) / area(track box) gate, lower end
      rho_max: 4.5                      # area(box) / area(track box) gate, upper end
      t_lost: 1                         # missed segments a lost track stays matchable
      max_mask_area_ratio: 0.4          # ValidBBox: mask/box area above this share of H*W is invalid
