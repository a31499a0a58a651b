"""
The rclpy layer: dynamics_node, plant_node, demo_setpoints and ``run_demo`` (``make run``).

Each Node subclass only creates its entities and hands every callback over
to the layer below (``upspru_dynamics.logic``) through ``msg_adapters``;
``node_parameters``, ``process`` and ``lean_spin`` are the rclpy glue every
node shares. The only package code, with ``testing``, that imports rclpy.
"""
