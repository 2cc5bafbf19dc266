"""Running a cuprl policy over ROS 1 (issue 6): the topic contract, the policy node and the simulator robot.

``cuprl.ros.contract`` is plain Python (no ROS needed); ``cuprl.ros.node`` (``cuprl ros-node``) and
``cuprl.ros.sim_robot`` (``cuprl ros-sim``) import rospy only when they run (see ``cuprl.ros._rospy``).
See docs/deployment.md.
"""
