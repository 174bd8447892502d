"""What the robot is and offers, shared by the robot side (``manualbot.execute``) and the world
side (``manualbot.sim``): the backend interface, joint trajectories, the IK protocol, the gripper's
geometry and the camera model. Nothing here reads a simulator.
"""
