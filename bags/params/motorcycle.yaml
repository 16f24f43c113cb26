# Fixed settings of the motorcycle bag's references and tests (CPU fp32, bundled weights).
# Also a valid --params-file for dr_stereo_node (the bag's images are png-compressed).
/**/dr_stereo_node:  # any namespace (the tests run it in /stereo)
  ros__parameters:
    checkpoint: ''
    device: cpu
    precision: fp32
    image_transport: compressed
    iterations: 4
    downscale: 0.5
