"""shimmy_ros: wheel shimmy simulation, analysis, monitoring and control for ROS 2."""

__version__ = "0.1.0"
