"""The simulated world: the field and its ground, the robot, PyBullet physics, crop
damage and the exact unicycle (Eq. 1). Imports nothing else from crowrow."""
