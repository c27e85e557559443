"""The ``reisom`` command line: one module per command under ``commands/`` (and ``bench/`` for benchmarks).

A command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``; it is found by
discovery, so adding a command touches no shared file. Commands keep their logic in reisom_core and import
rclpy only when they start ROS nodes.
"""
