"""ROS-free numerical core: robots, learners, the decomposition and its training schemes."""
