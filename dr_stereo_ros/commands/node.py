"""``dr_stereo_node``: set memory reuse and the transport, then spin the ROS 2 node."""

from __future__ import annotations

import sys
from typing import Any

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from ..inference import memory
from ..processing.parameters import NODE_NAME
from ..ros.node import DrStereoNode
from ..transport import apply_bundled_profile


def main(args: Any = None) -> int:
    """Run the node until shutdown; return 0 after a normal shutdown, 1 when it cannot start."""
    # Before any thread exists (DDS's, the worker), so that all share the heap that
    # keeps freed memory (inference/memory.py; DR_STEREO_MALLOC=default opts out).
    memory.reuse_freed_memory()
    # Before the participant exists: Fast DDS reads its profile once (docs/transport.md).
    transport = apply_bundled_profile()
    rclpy.init(args=args)
    # The executor exists before the (slow) node start, so that Ctrl-C at any time
    # after the startup log line lands in spin() or in this try block.
    executor = SingleThreadedExecutor()
    node = None
    try:
        try:
            node = DrStereoNode(transport=transport)
        except (ValueError, FileNotFoundError, ParameterException) as exc:
            rclpy.logging.get_logger(NODE_NAME).fatal(f'cannot start: {exc}')
            return 1
        executor.add_node(node)
        executor.spin()  # an unexpected error here ends the process with its traceback
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
