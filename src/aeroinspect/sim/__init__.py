"""Closed-loop inspection of a dark pressure vessel in MuJoCo (SPEC.md §6).

``world`` builds the vessel and the quadrotor as MJCF, ``render`` draws the stereo camera,
``vehicle`` holds the airframe, ``control`` the PX4-style cascade, ``estimator`` the IMU +
VO fusion, ``mission`` the waypoints and ``loop`` runs render → enhance → VO → control.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless by default; before mujoco is imported
