"""ROS-free, numpy-only AeroTrack algorithm: Recognizer → Segmenter → LIA."""
