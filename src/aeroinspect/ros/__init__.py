"""aeroinspect on ROS 1: message conversions (:mod:`.convert`, no ROS import) and the node
(:mod:`.node`, rospy)."""
