"""twsbr offline: simulation runs, batch / Monte Carlo engine, metrics, figures, README tables.

Applications built on the ROS-free algorithms of :mod:`twsbr_core` (no rclpy here either).
"""

__version__ = "0.1.0"
