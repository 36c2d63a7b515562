"""A fixed camera's image of the simulated world drawn as two layers: what stands still and
what moves. The camera fast path of issue 13.

PyBullet's TinyRenderer costs about in proportion to the pixels each triangle covers: the
table, the floor and the pack fill the whole 320x240 view and take two thirds of a render.
They move only when a part is picked, set down or removed. So mirror worlds (PyBullet
clients of their own) hold copies of the world's bodies in layers: the bodies that stand
still; each arm with the parts it holds; the scripted obstacles. A layer is drawn again only
when one of its bodies moved, appeared or went (an arm that waits is not drawn again), and
each pixel takes the nearest of the layers' fragments.

Why it is the same image: a depth buffer holds, per pixel, the least depth of the triangles
drawn over it, and the least over all triangles is the lesser of the least over each part.
Each copy is made from the same shapes (the same URDF files, the same boxes) and placed with
the same inputs as the world's body (the joint values, the position and quaternion last
handed to PyBullet), so each triangle falls on the same pixels with the same depths. On a
tie between layers the first layer's colour and label are kept (the depth is the same).
Proven by tests/world/test_layered_render.py and tests/runtime/test_exactness.py.

A copy takes its body's colour when it is made: nothing in a run changes colours (the
detector's dataset randomiser does, and renders the world itself, without layers).
"""

from __future__ import annotations

import numpy as np

from takeapart.world.quiet import quiet_stdout

with quiet_stdout():
    import pybullet as pb

from takeapart.runtime.interfaces import Frame
from takeapart.runtime.intrinsics import CameraIntrinsics
from takeapart.world.sim import (
    SimulatedCell,
    create_box_body,
    load_robot_body,
    render_buffers,
)

_UID_MASK = (1 << 24) - 1


class _Mirror:
    """A PyBullet client holding copies of some of the world's bodies."""

    def __init__(self, sim: SimulatedCell):
        self.sim = sim
        self.client = pb.connect(pb.DIRECT)
        self.uid: dict[str, int] = {}  # body name -> uid here
        self.q: dict[str, np.ndarray] = {}  # the joint values given to each robot copy

    def hold(self, names: set[str]) -> None:
        """Exactly these bodies, as the world has them now. On any change of the set every
        copy is made again in the world's order of bodies: the renderer draws in that order,
        and where two fragments tie in depth the first drawn keeps its colour."""
        if set(self.uid) == set(names):
            return
        sim = self.sim
        for u in self.uid.values():
            pb.removeBody(u, physicsClientId=self.client)
        self.uid, self.q = {}, {}
        for name in sorted(names, key=lambda n: sim._bodies[n]):
            if sim.body_kind(name) == "robot":
                robot = sim.cell.robot(name)
                self.uid[name] = load_robot_body(
                    self.client, sim.urdf_paths[name], robot.T_world_base
                )
            else:
                self.uid[name] = create_box_body(self.client, sim._boxes[name])

    def sync(self) -> None:
        """Every copy where the world's body is: the same joint values, the same base pose
        inputs."""
        sim = self.sim
        for name, u in self.uid.items():
            if sim.body_kind(name) == "robot":
                q = sim._q[name]
                if name in self.q and np.array_equal(self.q[name], q):
                    continue
                for j, v in zip(sim._joint_index[name], q, strict=True):
                    pb.resetJointState(u, j, float(v), physicsClientId=self.client)
                self.q[name] = q.copy()
            else:
                pos, orn = sim._pb_pose[name]
                pb.resetBasePositionAndOrientation(u, pos, orn, physicsClientId=self.client)

    def render(self, T: np.ndarray, K: CameraIntrinsics) -> tuple[np.ndarray, ...]:
        """(rgba, GL depth buffer, segmentation as indices into the world's labels)."""
        rgba, zbuf, seg = render_buffers(self.client, T, K, shadow=False)
        world = self.sim.label_lut()
        lut = np.full(max(self.uid.values(), default=0) + 2, -1, dtype=np.int32)
        for name, u in self.uid.items():
            lut[u] = world[self.sim._bodies[name]]
        # background (-1) has every low bit set: clipped onto the last entry, -1
        return rgba, zbuf, lut[np.minimum(seg & _UID_MASK, len(lut) - 1)]

    def close(self) -> None:
        if pb.isConnected(self.client):
            pb.disconnect(self.client)


class LayeredRenderer:
    """Shadowless renders of a `SimulatedCell`'s fixed cameras as layers (module
    docstring). The layers: the bodies that stand still, each arm with the parts it holds,
    the scripted obstacles. A layer is drawn again only when one of its bodies moved,
    appeared or went since it was drawn. Where two or more layers moved since the last frame
    (both arms at work) they are drawn once, together, from a mirror that holds every body
    that can move: one render costs less than two."""

    STILL = ""

    def __init__(self, sim: SimulatedCell):
        self.sim = sim
        self._mirrors: dict[str, _Mirror] = {}
        self._drawn: dict[str, tuple] = {}  # group -> the key its mirror's image was drawn at
        self._last: dict[str, tuple] = {}  # group -> its key at the last frame
        self._images: dict[tuple, tuple[np.ndarray, ...]] = {}
        self.layer_renders = 0  # renders made (for tests and benches)

    def _groups(self) -> dict[str, set[str]]:
        sim = self.sim
        held = sim.attached()
        groups: dict[str, set[str]] = {self.STILL: set()}
        for n in sim._bodies:
            kind = sim.body_kind(n)
            if n in held:
                groups.setdefault(f"robot:{held[n]}", set()).add(n)
            elif kind == "robot":
                groups.setdefault(f"robot:{n}", set()).add(n)
            elif kind == "obstacle":
                groups.setdefault("obstacles", set()).add(n)
            else:
                groups[self.STILL].add(n)
        return groups

    def _image(
        self, group: str, bodies: set[str], key: tuple, view: tuple, T: np.ndarray, K
    ) -> tuple:
        """The group's layer as it is now, from its own mirror (drawn again if it changed)."""
        if self._drawn.get(group) != key:
            mirror = self._mirrors.get(group)
            if mirror is None:
                mirror = self._mirrors[group] = _Mirror(self.sim)
            mirror.hold(bodies)
            mirror.sync()
            self._drawn[group] = key
            self._images = {k: v for k, v in self._images.items() if k[0] != group}
        image = self._images.get((group, *view))
        if image is None:
            image = self._images[(group, *view)] = self._mirrors[group].render(T, K)
            self.layer_renders += 1
        return image

    def render(self, name: str, T: np.ndarray, K: CameraIntrinsics) -> Frame:
        sim = self.sim
        T = np.asarray(T, float)
        view = (name, T.tobytes(), K)
        groups = self._groups()
        keys = {g: tuple(sorted((n, sim.moved.get(n, 0)) for n in b)) for g, b in groups.items()}
        moving = [g for g in groups if g != self.STILL and groups[g]]
        moved_now = [g for g in moving if self._last.get(g) != keys[g]]
        self._last = keys
        layers = [self._image(self.STILL, groups[self.STILL], keys[self.STILL], view, T, K)]
        if len(moved_now) >= 2:
            every = set().union(*(groups[g] for g in moving))
            together = ("together", tuple(sorted(keys[g] for g in moving)))
            layers.append(self._image("together", every, together, view, T, K))
        else:
            layers += [self._image(g, groups[g], keys[g], view, T, K) for g in moving]
        rgba, zbuf, seg = (a.copy() for a in layers[0])
        colour = rgba.view(np.uint32).reshape(zbuf.shape)  # a pixel's four bytes as one
        for l_rgba, l_z, l_seg in layers[1:]:
            # a body's fragment where nothing was drawn yet (the renderer draws one beyond
            # the far plane too), else the nearer; a tie keeps the earlier layer's
            front = (l_seg >= 0) & ((seg < 0) | (l_z < zbuf))
            np.copyto(colour, l_rgba.view(np.uint32).reshape(zbuf.shape), where=front)
            np.copyto(zbuf, l_z, where=front)
            np.copyto(seg, l_seg, where=front)
        return sim.frame_from_labels(name, T, K, rgba, zbuf, seg)

    def close(self) -> None:
        for m in self._mirrors.values():
            m.close()
