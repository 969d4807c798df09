"""
tracker_planner: motion strategies for maintaining visibility of a moving target.

The modules of this package (except ``tracker_planner.nodes``) are the
algorithm core: they import only the standard library, numpy, shapely,
scipy and pymunk, never rclpy or ``*_msgs``.
"""

__version__ = '0.1.0'
