"""ROS 2 node that wraps the simulated robot base (entry point: sim_node.node:main)."""
