"""
Benchmarks and the ONNX export check: development tools, not part of the runtime.

``dr-stereo-bench`` (:mod:`.bench`) times DR-Stereo variants against OpenCV SGBM
side by side and, with ``--node``, the node's throughput (:mod:`.bench_node`, which
drives a real ``dr_stereo_node`` and so the per-set pipeline); :mod:`.bench_batch`
times ``dr-stereo-batch`` against its worker count; ``dr-stereo-export``
(:mod:`.export`) writes and checks an ONNX export. The node, replay and batch never
import this package.
"""
