"""The simulated cell as a runtime: `runtime.SimRuntime` implements the robot, gripper and camera
interfaces of `takeapart.runtime` on the PyBullet ground truth (`takeapart.world.sim`), owns the
clock, and offers the simulator's contact judge (`judge.ContactJudge`), which only experiments,
tests and the run's result reporting read. It sits above both `runtime` and `world`, so neither
imports the other's implementation."""
