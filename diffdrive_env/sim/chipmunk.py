"""The one boundary between DiffDrive and pymunk's internals.

Everything else in the package uses pymunk's public API; what pymunk does not offer, or offers
only through Python property layers too slow for the substep loop, goes through this module:

- **C handles** (``space_handle``, ``body_handle``, ``constraint_handle``) and the Chipmunk
  functions the hot paths call with them (``body_get_position`` ... ``space_step``), straight
  through pymunk's cffi library. ``Robot.drive`` and ``BatchWorld.step`` call these per substep.
- **C addresses** (``function_address``, ``handle_address``): the same functions and handles as
  plain integers, for the compiled substep loops (``diffdrive_env.sim.native``) that call
  Chipmunk without going through Python at all.
- **Constraint order** (``readd_constraints``): Chipmunk solves constraints in the order they
  sit in its array, and removing one moves the last into its slot; re-adding a set in C
  restores a canonical order without touching pymunk's own records.
- **Memory workarounds**: ``release_handles`` (pymunk objects keep a cffi handle to themselves as
  Chipmunk's user data, a cycle only the full collector frees), ``unlink_handlers`` (a collision
  handler and its space hold each other), ``forget_static_shapes`` and ``drop_removed_shapes``
  (records pymunk keeps of shapes removed outside ``Space.step``).

Each workaround is written for the pymunk version ``PYMUNK_VERSION`` names, which
``tests/sim/test_chipmunk_boundary.py`` pins together with the behaviour each one works around.
"""

from __future__ import annotations

import weakref
from collections.abc import Iterable

import pymunk
from pymunk._chipmunk import ffi as _ffi
from pymunk._chipmunk import lib as _lib

PYMUNK_VERSION = "7.4"  # major.minor the private uses below are written for

# Chipmunk functions the substep loops call (cffi, no Python layer): C handles in, C values out.
body_get_position = _lib.cpBodyGetPosition
body_get_angle = _lib.cpBodyGetAngle
body_get_angular_velocity = _lib.cpBodyGetAngularVelocity
body_get_velocity = _lib.cpBodyGetVelocity
body_set_velocity = _lib.cpBodySetVelocity
body_set_angle = _lib.cpBodySetAngle
body_set_position = _lib.cpBodySetPosition
constraint_set_max_force = _lib.cpConstraintSetMaxForce
constraint_get_impulse = _lib.cpConstraintGetImpulse
pivot_joint_set_anchor_b = _lib.cpPivotJointSetAnchorB
groove_joint_set_anchor_b = _lib.cpGrooveJointSetAnchorB
space_step = _lib.cpSpaceStep


def space_handle(space: pymunk.Space):
    """The Chipmunk ``cpSpace*`` of a pymunk space (valid while the space lives)."""
    return space._space


def body_handle(body: pymunk.Body):
    """The Chipmunk ``cpBody*`` of a pymunk body (valid while the body lives)."""
    return body._body


def constraint_handle(constraint: pymunk.Constraint):
    """The Chipmunk ``cpConstraint*`` of a pymunk constraint (valid while it lives)."""
    return constraint._constraint


def function_address(name: str) -> int:
    """The address of the Chipmunk function ``name`` (``"cpSpaceStep"``, ...) in pymunk."""
    return int(_ffi.cast("uintptr_t", _ffi.addressof(_lib, name)))


def handle_address(handle) -> int:
    """A C handle (``space_handle``, ``body_handle``, ``constraint_handle``) as an integer. It is
    valid as long as the handle's object lives: keep the object (or the handle) with it."""
    return int(_ffi.cast("uintptr_t", handle))


def readd_constraints(space: pymunk.Space, constraints: Iterable[pymunk.Constraint]) -> None:
    """Remove ``constraints`` from Chipmunk's array and add them back in the given order.

    Straight to Chipmunk: pymunk's own records of the space's constraints stay as they were
    (the constraints are in the space before and after), only the solver's order changes.
    """
    ptr = space._space
    handles = [c._constraint for c in constraints]
    for c in handles:
        _lib.cpSpaceRemoveConstraint(ptr, c)
    for c in handles:
        _lib.cpSpaceAddConstraint(ptr, c)


def release_handles(objects: Iterable[object]) -> None:
    """Let pymunk bodies, shapes and constraints no space needs any more go by reference count.

    Each keeps a cffi handle to itself as Chipmunk's user data (pymunk's way to find it again
    from C), a cycle that only a full collection frees, with the Chipmunk memory behind it: the
    batched env's rebuilt rooms kept ~12 KB an episode that way. This clears both the
    handle and the user data, so using such an object in a space again raises RuntimeError
    (cffi's from_handle on NULL) instead of reaching freed memory. Only for objects the caller
    owns and has taken out of their space, or whose space is being freed.
    """
    for obj in objects:
        if isinstance(obj, pymunk.Shape):
            _lib.cpShapeSetUserData(obj._shape, _ffi.NULL)
            obj.__dict__.pop("_h", None)
        elif isinstance(obj, pymunk.Body):
            _lib.cpBodySetUserData(obj._body, _ffi.NULL)
            obj.__dict__.pop("_data_handle", None)
        elif isinstance(obj, pymunk.Constraint):
            _lib.cpConstraintSetUserData(obj._constraint, _ffi.NULL)
            obj.__dict__.pop("_data_handle", None)


def release_at_end(space: pymunk.Space) -> None:
    """``release_handles`` of everything ``space`` holds now, when the space itself goes (for a
    space whose contents never change: a ``World``'s)."""
    objects = [*space.shapes, *space.constraints, *space.bodies, space.static_body]
    weakref.finalize(space, release_handles, objects)


def _mute(handler) -> None:
    # The space is being freed: Chipmunk calls separate for every contact it still holds.
    handler.begin = None
    handler.separate = None
    handler._handler.userData = _ffi.NULL  # and its own handle cycle, as release_handles
    handler.__dict__.pop("_userData", None)


def unlink_handlers(space: pymunk.Space) -> None:
    """Let ``space`` be freed as soon as its last reference goes, not at a full collection.

    pymunk's collision handler keeps a strong reference to its space and the space one to the
    handler, so every space with a callback is cyclic garbage: freed only when Python's cyclic
    collector next sweeps its oldest generation, which a long run reaches after hundreds of
    episodes (Chipmunk's pools are some 30 KB a space, invisible to the collector's thresholds;
    RSS grew ~5 MB over 200 episodes of the single env). Each handler gets a weak
    proxy of the space instead, and a finalizer mutes its callbacks before Chipmunk's free calls
    ``separate`` for the contacts left. Call it after every ``on_collision`` and after a copy
    (pickling rebuilds the handlers).
    """
    for handler in space._handlers.values():
        if not isinstance(handler._space, weakref.ProxyType):
            handler._space = weakref.proxy(space)
            weakref.finalize(space, _mute, handler)


def forget_static_shapes(space: pymunk.Space, shapes: Iterable[pymunk.Shape]) -> None:
    """Drop removed static ``shapes`` from the static body's record of its shapes, which
    ``Space.remove`` leaves (it would keep them alive for the space's life)."""
    records = space.static_body._shapes
    for shape in shapes:
        records.pop(shape, None)


def drop_removed_shapes(space: pymunk.Space) -> None:
    """Let shapes removed from ``space`` go now: pymunk keeps them until its next
    ``Space.step``, which never comes where the substeps call ``space_step`` (nothing is
    removed mid-step there)."""
    space._removed_shapes.clear()


def removed_shapes(space: pymunk.Space) -> int:
    """How many removed shapes pymunk still keeps for ``space`` (for tests)."""
    return len(space._removed_shapes)
