"""ROS 2 node that segments RGB images (entry point: sem_seg_node.node:main)."""
