"""Many bags at once: ``dr-stereo-batch`` on local processes or Ray (docs/batch.md)."""
