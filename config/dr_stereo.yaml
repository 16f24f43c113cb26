# Defaults of dr_stereo_node (see dr_stereo_ros/processing/parameters.py for ranges).
#   ros2 run dr_stereo_ros dr_stereo_node --ros-args --params-file config/dr_stereo.yaml
# dr-stereo-replay reads the same file (--params-file).
/**/dr_stereo_node:  # in any namespace (a bare "dr_stereo_node:" only matches /dr_stereo_node)
  ros__parameters:
    # --- model (read-only: a change needs a restart) ---
    checkpoint: ''          # empty = the shipped network that weights names
    weights: default        # default (accurate) | fast (several times faster on a CPU); used when checkpoint is empty
    device: auto            # auto | cpu | cuda | cuda:N
    precision: auto         # auto (bf16 on AMX/AVX512-BF16 CPUs and CUDA) | fp32 | bf16 | fp16 | int8 (openvino)
    backend: torch          # torch | onnxruntime | openvino (ONNX export, cached per size)
    image_transport: raw    # raw | compressed (.../image_rect/compressed, jpeg or png)
    # --- processing (live: `ros2 param set` applies from the next pair) ---
    iterations: 0           # GRU updates per pair; 0 = the network's default
    downscale: 1.0          # network input scale in (0, 1]; outputs stay full size
    max_memory_mb: 0        # MiB per inference; larger pairs run downscaled; 0 = auto
    max_disparity: 0.0      # px; larger disparities are invalid; 0 = network range
    gate_mode: error_rate   # depth_filtered: error_rate (per-frame risk control) | threshold
    max_error_rate: 0.03    # error_rate: expected bad-2 fraction of the kept pixels
    uncertainty_threshold: 0.5  # threshold: keeps pixels with uncertainty <= this
    min_depth: 0.0          # m; closer -> -Inf (REP 117); 0 = no limit
    max_depth: 0.0          # m; farther -> +Inf (REP 117); 0 = no limit
    publish_points: false   # organised xyz+rgb PointCloud2 on points2
    # --- synchronisation (stereo_image_proc names; live) ---
    approximate_sync: false
    approximate_sync_tolerance_seconds: 0.0  # max stamp gap; 0.0 = nearest, no bound
    queue_size: 5
