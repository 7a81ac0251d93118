"""ROS 2 adapters: message conversion, the live node, bag replay. The only rclpy users."""
