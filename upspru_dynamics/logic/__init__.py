"""
What the nodes decide, without ROS: the layer between the core and the rclpy nodes.

``serving`` (``Server``: dynamics_node's whole decision for one setpoint),
``watchdog`` (levels, reasons, the latch), ``trajectory_judge`` (a
trajectory judged whole), ``sync`` (exact and latest synchronisation),
``losses`` (sequence gaps: what DDS lost), ``measured`` (forward kinematics
of joint states, the tracking error), ``latency`` (``max_latency``),
``status_rate`` (when a status goes out, and the worst level it shows),
``plant_server`` (plant_node's decisions), ``flow`` and ``schedule``
(demo_setpoints' flow window and time axis), ``param_table`` with
``dynamics_node_parameters`` and ``plant_node_parameters`` (each node's
parameters, written once; what they share: ``shared_parameters``),
``loop_wiring`` (the closed loop's depths and demo parameters). Imports
the core only; tested without DDS.
"""
