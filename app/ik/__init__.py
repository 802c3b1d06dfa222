"""Arm reachability for detected grasps: the robot model (``robot.py``), where it stands (``base_pose.py``), IK with pink (``reachability.py``)."""
