"""
Many bags at once: ``dr-stereo-batch`` over local processes or a Ray cluster.

Each bag (or chunk of a long bag's sets) is replayed by the very function of
``dr-stereo-replay`` (:func:`~dr_stereo_ros.replay.offline.replay_bag`) in a
worker that loads the model once; the parts are reassembled in stamp order into
one output bag per input, bit-identical to a replay of that bag at the same
settings and thread count. :class:`~.runner.BatchRun` is the batch,
:mod:`.local` and :mod:`.ray_engine` the engines, :mod:`dr_stereo_ros.commands.batch`
the command.
"""
