"""
Benchmarks: development tools, not part of the runtime.

``dr-stereo-bench`` (:mod:`dr_stereo_ros.commands.bench`) times DR-Stereo variants
against OpenCV SGBM side by side with :mod:`.bench_core` and, with ``--node``, the
node's throughput (:mod:`.bench_node`, which drives a real ``dr_stereo_node`` and so
the per-set pipeline); :mod:`.bench_batch` times ``dr-stereo-batch`` against its
worker count. The node, replay and batch never import this package.
"""
