"""ROS 2 nodes: thin rclpy wrappers around the rbla_ros core."""
