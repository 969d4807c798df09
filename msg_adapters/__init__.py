"""
Conversions between core types and ROS 2 messages (the only layer that knows both).

Free, typed functions named ``x_to_ros`` / ``x_from_ros``; message types are
imported under aliases (``Pose as RosPose``).
"""
