"""
Self-supervised adaptation of DR-Stereo to unlabeled recordings (``dr-stereo-adapt``).

See docs/adaptation.md.
"""
