"""ROS 2 nodes: the only layer that imports rclpy; each node translates between topics and the core."""

import sys

# `python -m shimmy_ros.nodes.<executable>`: while runpy locates the module, sys.argv[0] is "-m" (as
# the Python docs state), and this package is imported before the module's own heavy imports. A stop
# asked for from here on is kept (see early_stop); library imports are left alone.
if sys.argv[:1] == ["-m"]:
    from shimmy_ros.nodes.early_stop import catch_early

    catch_early()
