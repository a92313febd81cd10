"""rosbag2 bags with MCAP storage from raw CDR bytes: writer, reader, crash recovery (no ROS imports)."""
