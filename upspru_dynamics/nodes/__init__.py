"""
ROS 2 executables of upspru_dynamics: dynamics_node, demo_setpoints and the run_demo harness.

The node logic lives in pure modules (``upspru_dynamics.watchdog``,
``sync``, ``node_parameters``); the Node subclasses only translate and
delegate.
"""
