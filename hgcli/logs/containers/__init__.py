"""Log containers: MCAP, ROS 2 bags, ROS 1 bags, each read behind one protocol (base)."""
