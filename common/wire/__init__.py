"""The wire: zenoh key expressions, messages and their codecs (`protocol`), sessions
(`session`) and one process's endpoint (`endpoint`: numbered sends, one inbox with liveliness).

The only part of `common` that imports zenoh (with `common.ros2.rmw_zenoh`); the messages are
specified in docs/protocol.md.
"""
