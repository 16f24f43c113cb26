"""
Stereo data: the pair type, dataset file formats and readers, the procedural generator.

Sits under training, evaluation and processing; imports only :mod:`..geometry`.
Submodules: ``pair`` (:class:`StereoPair`), ``formats`` (PFM, KITTI PNG, Middlebury
calib.txt), ``datasets`` (readers and their registry, :func:`open_dataset`),
``synthetic`` (the procedural generator), ``motorcycle`` (the held-out real pair) and
``sources`` (the named pair sets of ``dr-stereo-eval``). Only the pair type is
imported here: the readers and the generator load torch.
"""

from .pair import StereoPair

__all__ = ['StereoPair']
