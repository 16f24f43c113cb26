"""
Self-supervised adaptation of DR-Stereo to a user's own unlabeled recordings.

``dr-stereo-adapt`` (:mod:`dr_stereo_ros.commands.adapt`) reads rectified pairs
(:mod:`.inputs`), fine-tunes a few parts of the network with GT-free losses
(:mod:`.losses`, :mod:`.loop`), scores the result on held-back frames without ground
truth (:mod:`.guard`) and writes a normal checkpoint only when it does not look worse
(:mod:`.output`).
See docs/adaptation.md.
"""
