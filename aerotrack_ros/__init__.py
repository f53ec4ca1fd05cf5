"""aerotrack_ros: streaming open-vocabulary video instance segmentation for UAV video (AeroTrack)."""

__version__ = "0.1.0"
