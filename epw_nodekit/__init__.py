"""What every node of the graph shares (the only package besides the nodes that uses rclpy).

- :mod:`.params`: declared, validated ROS parameters;
- :mod:`.nodebase`: :class:`~.nodebase.SilNode`, the base of every node (start-up, deadlines,
  diagnostics, its own bag part, shutdown);
- :mod:`.views`: topics published only while something subscribes.
"""
