"""ROS 2 node that runs the exploration policy (entry point: policy_node.node:main)."""
