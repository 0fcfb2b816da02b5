"""One engine boundary: pymunk's internals are used in ``diffdrive_env/sim/chipmunk.py`` only,
and each workaround there is pinned to the pymunk version and the behaviour it works around.

If pymunk changes, these tests say which workaround to revisit: a test named
``test_pymunk_still_...`` fails when pymunk no longer behaves the way the workaround assumes
(it may have become unnecessary, or wrong), and the paired check shows the workaround works.
"""

from __future__ import annotations

import ast
import gc
import weakref
from pathlib import Path

import numpy as np
import pymunk
import pymunk.batch as pbatch
import pytest

from diffdrive_env.sim import chipmunk
from tests.env.test_memory import LINUX, rss_mb

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("diffdrive_env", "baselines", "deduction", "benchmarks")
BOUNDARY = ROOT / "diffdrive_env" / "sim" / "chipmunk.py"
# pymunk's private attributes the boundary uses (the C handles and the records it trims).
PRIVATE = {
    "_space",
    "_body",
    "_constraint",
    "_shape",
    "_shapes",
    "_handlers",
    "_removed_shapes",
    "_h",
    "_data_handle",
    "_handler",
    "_userData",
}


def _modules():
    for package in PACKAGES:
        yield from sorted((ROOT / package).rglob("*.py"))


def _private_uses(path: Path) -> list[str]:
    source = path.read_text()
    tree = ast.parse(source)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr in PRIVATE:
            found.append(f"{path.relative_to(ROOT)}:{node.lineno} .{node.attr}")
        elif isinstance(node, ast.ImportFrom) and "_chipmunk" in (node.module or ""):
            found.append(f"{path.relative_to(ROOT)}:{node.lineno} from {node.module}")
        elif isinstance(node, ast.Import):
            found += [
                f"{path.relative_to(ROOT)}:{node.lineno} import {a.name}"
                for a in node.names
                if "_chipmunk" in a.name
            ]
        elif isinstance(node, ast.Constant) and node.value in PRIVATE | {"_chipmunk"}:
            found.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.value!r}")  # getattr
    return found


def test_pymunk_internals_are_used_in_the_boundary_module_only():
    modules = list(_modules())
    assert BOUNDARY in modules and len(modules) > 50
    outside = [use for path in modules if path != BOUNDARY for use in _private_uses(path)]
    assert not outside, outside
    assert _private_uses(BOUNDARY), "the scan finds nothing: it is broken"


def test_the_workarounds_are_for_the_installed_pymunk():
    assert pymunk.version.startswith(chipmunk.PYMUNK_VERSION + "."), (
        f"sim/chipmunk.py is written for pymunk {chipmunk.PYMUNK_VERSION}, found "
        f"{pymunk.version}: check each workaround against the tests of this file"
    )


@pytest.fixture
def no_collector():
    gc.collect()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def _removed_body_and_shape():
    space = pymunk.Space()
    body = pymunk.Body(1.0, 1.0)
    shape = pymunk.Circle(body, 0.5)
    joint = pymunk.PivotJoint(body, space.static_body, (0, 0))
    space.add(body, shape, joint)
    space.step(0.01)
    space.remove(joint, shape, body)
    space.step(0.01)  # pymunk lets its removed shapes go at a step
    return space, (body, shape, joint)


def test_pymunk_still_keeps_a_removed_object_alive_by_its_user_data_handle(no_collector):
    space, objects = _removed_body_and_shape()
    refs = [weakref.ref(o) for o in objects]
    del objects
    assert all(r() is not None for r in refs)  # a self-cycle: the cffi handle in the user data
    space, objects = _removed_body_and_shape()
    refs = [weakref.ref(o) for o in objects]
    chipmunk.release_handles(objects)
    del objects
    assert all(r() is None for r in refs)


def _space_with_a_handler(recorder):
    space = pymunk.Space()
    space.on_collision(1, 2, begin=recorder.begin)
    return space


class _Recorder:
    def begin(self, arbiter, space, data):
        pass


def test_pymunk_still_ties_a_space_and_its_collision_handler_in_a_cycle(no_collector):
    space = _space_with_a_handler(_Recorder())
    ref = weakref.ref(space)
    del space
    assert ref() is not None  # freed only by the cyclic collector
    space = _space_with_a_handler(_Recorder())
    chipmunk.unlink_handlers(space)
    ref = weakref.ref(space)
    del space
    assert ref() is None


def test_pymunk_still_records_removed_static_shapes_until_told(no_collector):
    space = pymunk.Space()
    shape = pymunk.Segment(space.static_body, (0, 0), (1, 0), 0.1)
    space.add(shape)
    space.remove(shape)
    assert chipmunk.removed_shapes(space) == 1  # kept until the next Space.step
    assert shape in space.static_body.shapes  # the static body's record outlives the removal
    chipmunk.forget_static_shapes(space, [shape])
    chipmunk.drop_removed_shapes(space)
    chipmunk.release_handles([shape])
    assert chipmunk.removed_shapes(space) == 0 and shape not in space.static_body.shapes
    ref = weakref.ref(shape)
    del shape
    assert ref() is None


def _last_applied(space, body) -> float:
    """Which velocity constraint Chipmunk applied last: with one solver iteration, each pivot to
    a kinematic body sets the body's velocity to that body's, so the last one wins."""
    body.velocity = (0.0, 0.0)
    space.step(0.01)
    return round(body.velocity.x, 9)


def test_chipmunk_still_fills_a_removed_constraints_slot_with_the_last_and_readd_reorders():
    space = pymunk.Space()
    space.iterations = 1
    body = pymunk.Body(1.0, 1.0)
    space.add(body)
    joints = []
    for speed in (1.0, 2.0, 3.0):
        frame = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        frame.velocity = (speed, 0.0)
        joint = pymunk.PivotJoint(body, frame, (0, 0), (0, 0))
        joint.max_bias = 0.0
        space.add(frame, joint)
        joints.append(joint)
    assert _last_applied(space, body) == 3.0  # in the order added
    space.remove(joints[0])  # Chipmunk moves the last (3) into the first slot: [3, 2]
    assert _last_applied(space, body) == 2.0
    chipmunk.readd_constraints(space, joints[1:])  # back to [2, 3]
    assert _last_applied(space, body) == 3.0
    assert set(space.constraints) == set(joints[1:])  # pymunk's own records unchanged


def test_the_c_handles_drive_the_same_objects_as_pymunk():
    space = pymunk.Space()
    body = pymunk.Body(2.0, 1.0)
    joint = pymunk.PivotJoint(body, space.static_body, (0, 0))
    space.add(body, joint)
    chipmunk.body_set_velocity(chipmunk.body_handle(body), (0.5, -1.0))
    chipmunk.body_set_angle(chipmunk.body_handle(body), 0.25)
    chipmunk.constraint_set_max_force(chipmunk.constraint_handle(joint), 7.0)
    assert body.velocity == (0.5, -1.0) and body.angle == 0.25 and joint.max_force == 7.0
    joint.max_force = 0.0
    chipmunk.space_step(chipmunk.space_handle(space), 0.5)
    assert body.position == (0.25, -0.5)
    got = chipmunk.body_get_position(chipmunk.body_handle(body))
    assert (got.x, got.y) == (0.25, -0.5)


@pytest.mark.skipif(not LINUX, reason="reads /proc/self/statm")
def test_pymunk_still_leaks_a_fresh_batch_buffer_and_not_a_reused_one():
    """Why ``BatchWorld`` reuses its ``pymunk.batch.Buffer``s: each fresh one mallocs native
    arrays pymunk never frees (~150 bytes each)."""
    space = pymunk.Space()
    for _ in range(8):
        space.add(pymunk.Body(1.0, 1.0))
    fields = pbatch.BodyFields.POSITION | pbatch.BodyFields.VELOCITY

    def grow(fresh: bool, count: int = 40_000) -> float:
        buf = pbatch.Buffer()
        before = rss_mb(trim=True)
        for _ in range(count):
            if fresh:
                buf = pbatch.Buffer()
            buf.clear()
            pbatch.get_space_bodies(space, fields, buf)
        np.frombuffer(buf.float_buf(), dtype=np.float64)
        return rss_mb(trim=True) - before

    grow(False, 1000)  # warm-up
    reused, fresh = grow(False), grow(True)
    assert reused < 0.5, f"a reused buffer grew RSS by {reused:.2f} MB"
    assert fresh > 2.0, f"40k fresh buffers grew RSS by {fresh:.2f} MB only: no leak any more?"
