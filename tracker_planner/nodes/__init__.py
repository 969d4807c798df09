"""ROS 2 nodes: thin wrappers of the core (the only modules here that import rclpy)."""
