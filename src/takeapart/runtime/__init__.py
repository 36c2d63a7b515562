"""Where the world and the robots meet: the clock, the robot, gripper and camera interfaces
(`interfaces`), and their simulated implementation (`simulated`, on PyBullet) with the
simulator's contact judge (`judge`). A real cell plugs in here later."""
