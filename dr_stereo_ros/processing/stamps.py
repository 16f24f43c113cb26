"""The stamp conversions at their former path (they live in :mod:`.sync`)."""

from .sync import header_stamp_ns, NANOSECONDS_PER_SECOND, ns_to_stamp, stamp_to_ns

__all__ = ['NANOSECONDS_PER_SECOND', 'header_stamp_ns', 'ns_to_stamp', 'stamp_to_ns']
