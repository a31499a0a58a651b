"""
The checkout's development kit, shared by ``test/`` and ``bench/`` (not installed).

``harness``: the colcon build of this checkout, child processes started as
``ros2 run`` would, parameter clients; ``domains``: the one registry of DDS
domain numbers; ``expected``: the core's answer to a setpoint row, as the node
must publish it; ``loop_harness`` and ``integration_topics``: the closed loop
and the integration topics' messages; ``plant_peer``: a command publisher
and joint-state recorder matched with plant_node; ``hostile_floats``: the
float bit patterns the codec tests pass through.
"""
