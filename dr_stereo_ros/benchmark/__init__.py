"""Benchmarks (``dr-stereo-bench``, ``bench_batch``): dev tools the runtime never imports."""
