"""
The command-line tools: one module per console script of setup.py.

``dr_stereo_node`` (:mod:`.node`), ``dr-stereo-train`` (:mod:`.train`),
``dr-stereo-eval`` (:mod:`.evaluate`), ``dr-stereo-calibrate`` (:mod:`.calibrate`),
``dr-stereo-replay`` (:mod:`.replay`), ``dr-stereo-batch`` (:mod:`.batch`),
``dr-stereo-bench`` (:mod:`.bench`), ``dr-stereo-export`` (:mod:`.export`) and
``dr-stereo-adapt`` (:mod:`.adapt`); :mod:`.options` holds the options several of
them share. Each parses its options and composes the parts below it: this is the
top layer, and no other part of the package imports it (test/repo/test_architecture.py).
"""
