"""The wire: the transport seam (`bus`) with its zenoh (`zenoh_bus`, `session`) and in-process
(`inprocess_bus`) implementations, the keys, messages and codecs of a run (`protocol`) and of
the planning service (`service_protocol`), and one process's endpoint on a bus (`endpoint`).

Only `zenoh_bus` and `session` import zenoh (with `common.ros2.rmw_zenoh`); the messages are
specified in docs/protocol.md.
"""
