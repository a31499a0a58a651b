"""
ROS 2 executables of upspru_dynamics: dynamics_node, demo_setpoints and the run_demo harness.

The node logic lives in modules without ROS (``upspru_dynamics.logic.serving``,
``watchdog``, ``param_table``, ``dynamics_node_parameters``; here ``sync``
and ``losses``); the Node subclasses only translate and delegate, and
``node_parameters`` / ``process`` are the rclpy glue every node shares.
"""
