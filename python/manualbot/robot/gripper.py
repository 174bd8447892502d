"""The robot's parallel two-finger gripper: its geometry as the skills and the simulator use it.

Lengths in metres along the tool z axis (the approach direction) from the arm's flange.
"""

import numpy as np

PALM_LENGTH = 0.05
FINGER_LENGTH = 0.07
FINGER_HALF = (0.012, 0.006, FINGER_LENGTH / 2)  # (x width, y thickness, z length)
FINGER_STROKE = 0.055  # each finger: 0 = closed on the centre line, 0.055 = open
TCP_OFFSET = PALM_LENGTH + 0.045  # flange -> grasp centre along z (palm face 4.5 cm behind)
FINGERTIP_OFFSET = PALM_LENGTH + FINGER_LENGTH  # flange -> finger tips along z

#: The stated hand-gripper transform: the glove's hand frame (z from the back of the hand towards
#: the finger tips, y from the thumb towards the index finger; :mod:`manualbot.tracking.hand`)
#: maps onto the tool frame (z the approach direction, y the fingers' closing direction) as is.
HAND_TO_TOOL = np.eye(3)
