"""
The ROS 2 nodes of kdecomp_ros: sim_arm, learner, evaluator (and recorder).

Each module holds one node class, its parameter table `SPECS` (mirrored by
config/<node>.yaml) and a `main()` for `python -m kdecomp_ros.nodes.<node>` and the
installed executables.
"""
