"""ROS 2 node that builds the maps and the score (entry point: mapper_node.node:main)."""
