# The CPU-budget `fast` network (docs/fast.md) with a gate its calibration can meet.
#   ros2 run dr_stereo_ros dr_stereo_node --ros-args --params-file config/dr_stereo_fast.yaml
# dr-stereo-replay reads it too (--params-file). Every other parameter keeps its default
# (config/dr_stereo.yaml lists them all).
/**/dr_stereo_node:
  ros__parameters:
    weights: fast           # the shipped fast weights, 2 refinement updates
    max_error_rate: 0.10    # their calibrated error probability is never below 0.045
