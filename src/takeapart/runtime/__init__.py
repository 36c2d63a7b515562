"""Where the world and the robots meet: the clock, the robot, gripper and camera interfaces
(`interfaces`, in the spirit of ros2_control's hardware interfaces), the camera model
(`intrinsics`) and the fast-path switches (`fast`). Nothing here imports a simulator: the
simulated implementation lives in `takeapart.sim` (on PyBullet, with the contact judge), and a
real cell's drivers would plug in beside it."""
