"""The hand's clearance from the perceived appliances (robot side, :mod:`manualbot.execute.clearance`).

The signed distances to the model's solids are checked against MuJoCo's own geom distance
(``mj_geomDistance``) from a small probe sphere, for every solid kind the distance is exact for.
"""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from manualbot.execute.clearance import geom_distance, hand_spheres  # noqa: E402
from manualbot.mjcf import Geom  # noqa: E402
from manualbot.robot.gripper import FINGER_HALF, FINGER_LENGTH, PALM_LENGTH, TCP_OFFSET  # noqa: E402

PROBE_R = 0.001  # m

XML = """
<mujoco>
  <worldbody>
    <body name="solids" pos="0.1 -0.05 0.2" euler="20 -35 50">
      <geom name="box" type="box" size="0.04 0.02 0.03" pos="0.1 0 0"/>
      <geom name="capsule" type="capsule" size="0.015 0.05" pos="-0.1 0 0" euler="0 90 0"/>
      <geom name="cylinder" type="cylinder" size="0.03 0.04" pos="0 0.12 0" euler="30 0 0"/>
      <geom name="sphere" type="sphere" size="0.025" pos="0 -0.12 0.02"/>
    </body>
    <body name="probe" mocap="true">
      <geom name="probe" type="sphere" size="0.001" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_signed_distances_match_mujocos_geom_distance() -> None:
    m = mujoco.MjModel.from_xml_string(XML)
    d = mujoco.MjData(m)
    probe = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "probe")
    rng = np.random.default_rng(7)
    checked = 0
    for name in ("box", "capsule", "cylinder", "sphere"):
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        mujoco.mj_forward(m, d)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = d.geom_xmat[gid].reshape(3, 3), d.geom_xpos[gid]
        size = m.geom_size[gid]
        params = {"box": tuple(size), "capsule": tuple(size[:2]), "cylinder": tuple(size[:2]), "sphere": (size[0],)}[name]
        g = Geom(name, 0, name, params, np.eye(4), (1.0, 1.0, 1.0, 1.0))
        for _ in range(40):
            p = T[:3, 3] + rng.uniform(-0.09, 0.09, 3)
            d.mocap_pos[0] = p
            mujoco.mj_forward(m, d)
            ours = float(geom_distance(g, T, p[None])[0])
            if ours < 0.002:
                continue  # inside or touching: MuJoCo reports a penetration depth, not a distance
            theirs = mujoco.mj_geomDistance(m, d, gid, probe, 1.0, None) + PROBE_R
            assert ours == pytest.approx(theirs, abs=2e-4), (name, p)
            checked += 1
    assert checked > 60
    inside = geom_distance(Geom("b", 0, "box", (0.04, 0.02, 0.03), np.eye(4), (1, 1, 1, 1)), np.eye(4), np.array([[0.0, 0.015, 0.0]]))
    assert inside[0] == pytest.approx(-0.005)  # negative inside: 5 mm to the nearest face


def test_the_hand_spheres_cover_the_palm_and_the_open_fingers() -> None:
    """Points on the palm's and the fingers' outer surfaces at an opening lie within the spheres."""
    opening = 0.03
    c, r = hand_spheres(opening)
    z_palm = -TCP_OFFSET + np.linspace(0.1, 0.9, 5) * PALM_LENGTH
    z_finger = -TCP_OFFSET + PALM_LENGTH + np.linspace(0.15, 0.85, 5) * FINGER_LENGTH
    pts = [(x, y, z) for z in z_palm for x in (-0.02, 0.0, 0.02) for y in (-0.03, 0.0, 0.03)]
    pts += [(x, s * (opening + 2 * FINGER_HALF[1]), z) for z in z_finger for x in (-0.008, 0.0, 0.008) for s in (-1, 1)]
    covered = np.linalg.norm(np.asarray(pts)[:, None] - c[None], axis=2) <= r[None] + 1e-9
    assert covered.any(axis=1).all()
    # between the fingers (where a handle goes) stays free
    assert (np.linalg.norm(c, axis=1) > r).all()
