"""Stream pipeline: multi-rate synchronisation, estimation and inverse dynamics, no ROS."""
