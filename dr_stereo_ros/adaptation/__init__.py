"""Self-supervised adaptation to unlabeled recordings (``dr-stereo-adapt``; docs/adaptation.md)."""
