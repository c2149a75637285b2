"""Robots: the robot file, where a log's description comes from, drafts of one, its URDF,
and its motor signals brought to the link side."""
