"""ROS 2 glue: the only subpackage of semantic_exploration that imports rclpy."""
