"""The geodesic behind SPL v2 (baselines/geodesic.py): closed forms, the outer/inner bracket, and
agreement with an independent shapely + networkx visibility graph on the dev split's legs."""

from __future__ import annotations

import math

import gymnasium as gym
import networkx as nx
import numpy as np
import pytest
import shapely

from baselines.geodesic import FreeSpace, free_space, grow_polygon
from baselines.scripted import GoToGoal
from diffdrive_env.sim.scenes import ARENA_BOUNDS, box, paper_scene

DEV_SEEDS = [10_000_000 + k for k in range(10)]
REFERENCES: dict = {}  # the reference graph of each layout met


def around_disc(d: float, radius: float) -> float:
    """Shortest path from (-d, 0) to (d, 0) around a disc of ``radius`` at the origin: two
    tangents and the arc between their touching points."""
    tangent = math.sqrt(d * d - radius * radius)
    return 2 * tangent + radius * (math.pi - 2 * math.acos(radius / d))


def test_empty_room_is_euclidean_and_the_disc_takes_its_radius_off():
    space = FreeSpace([], 0.2)
    assert space.distance((-1.0, -2.0), (2.0, 2.0)) == pytest.approx(5.0, rel=1e-12)
    assert space.distance_to_disc((-1.0, -2.0), (2.0, 2.0), 0.2) == pytest.approx(4.8, rel=1e-12)
    assert space.distance_to_disc((0.0, 0.0), (0.1, 0.0), 0.2) == 0.0  # already inside


@pytest.mark.parametrize("radius", [0.05, 0.2, 0.5])
def test_path_round_a_grown_point_is_the_closed_form_and_bracketed(radius):
    """A tiny square grown by r is a disc of radius r: the outer polygons give an upper bound,
    the inner ones a lower bound, both within 0.02 % of the tangent-arc-tangent length."""
    speck = box(0.0, 0.0, 1e-9, 1e-9)
    exact = around_disc(2.0, radius)
    upper = FreeSpace([speck], radius).distance((-2.0, 0.0), (2.0, 0.0))
    lower = FreeSpace([speck], radius, outer=False).distance((-2.0, 0.0), (2.0, 0.0))
    assert lower <= exact + 1e-9 <= upper + 2e-9
    assert upper == pytest.approx(exact, rel=2e-4)
    assert lower == pytest.approx(exact, rel=2e-4)


def test_path_round_a_wall_of_boxes_wraps_the_far_corners():
    """A 2 m wall in the middle: the path goes round its end, over the grown corner; the
    shortest such path touches the corner disc of radius r about the wall's end."""
    r = 0.2
    wall = box(0.0, 0.5, 0.1, 4.0)  # x in [-0.05, 0.05], y in [-1.5, 2.5]
    space = FreeSpace([wall], r)
    s, g = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
    # under the wall: round the corner discs of radius r about (-0.05, -1.5) and (0.05, -1.5)
    corner = np.array([-0.05, -1.5])
    d_corner = np.hypot(*(s - corner))
    tangent = math.sqrt(d_corner**2 - r**2)
    to_s = math.atan2(*(s - corner)[::-1])
    touch = to_s + math.acos(r / d_corner)  # the touching point, on the corner's left
    arc = 1.5 * math.pi - touch  # from there round to the bottom side (angle -pi/2)
    expected = 2 * (tangent + r * arc) + 0.1
    assert space.distance(s, g) == pytest.approx(expected, rel=2e-4)


def test_start_in_collision_leaves_by_the_shortest_way_out():
    r = 0.2
    space = FreeSpace([box(0.0, 0.0, 1.0, 1.0)], r)  # grown: |x|, |y| <= 0.7 (rounded corners)
    start = np.array([0.6, 0.0])  # 0.1 m inside the grown right side
    assert not space.is_free(start)[0]
    free, out = space.nearest_free(start)
    assert out == pytest.approx(0.1, abs=1e-6) and free[0] == pytest.approx(0.7, abs=1e-6)
    goal = np.array([2.0, 0.0])
    assert space.distance_to_disc(start, goal, 0.2) == pytest.approx(0.1 + 1.3 - 0.2, abs=1e-6)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: grow_polygon([[0, 0], [1, 0]], 0.1), "k >= 3"),
        (lambda: grow_polygon([[0, 0], [0, 1], [1, 0]], 0.1), "counter-clockwise"),
        (lambda: grow_polygon([[0, 0], [2, 0], [1, 0.1], [2, 1], [0, 1]], 0.1), "convex"),
        (lambda: grow_polygon([[0, 0], [1, 0], [0, np.nan]], 0.1), "finite"),
        (lambda: grow_polygon([[0, 0], [1, 0], [0, 1]], -0.1), "radius"),
        (lambda: grow_polygon([[0, 0], [1, 0], [0, 1]], 0.1, arc_step=1.0), "arc_step"),
        (lambda: FreeSpace([], 3.5), "does not fit"),
        (lambda: FreeSpace([], -0.1), "radius"),
        (lambda: FreeSpace([], np.nan), "radius"),
        (lambda: FreeSpace([], 0.2).distance((0, 0), (9, 0)), "goal .* not a free position"),
        (lambda: FreeSpace([], 0.2).distance((np.inf, 0), (1, 0)), "finite point"),
        (lambda: FreeSpace([], 0.2).distance("here", (1, 0)), "point"),
        (lambda: FreeSpace([], 0.2).distance_to_disc((0, 0), (2.7, 0), 0.2), "not entirely"),
        (lambda: FreeSpace([], 0.2).distance_to_disc((0, 0), (1, 0), -1.0), "disc_radius"),
    ],
)
def test_bad_input_is_a_clear_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_unreachable_goal_is_inf():
    r = 0.2
    walls = [box(0.0, 0.0, 0.2, 6.2)]  # splits the arena in two
    assert math.isinf(FreeSpace(walls, r).distance((-1.0, 0.0), (1.0, 0.0)))


def test_cached_free_space_gives_the_same_bits():
    polys = paper_scene().obstacles
    fresh = FreeSpace(polys, 0.2).distance_to_disc((-2.2, -2.2), (2.0, 0.5), 0.2)
    assert free_space(polys, 0.2).distance_to_disc((-2.2, -2.2), (2.0, 0.5), 0.2) == fresh
    assert free_space([p.copy() for p in polys], 0.2) is free_space(polys, 0.2)


# -- independent check: shapely's buffer and covers, networkx's Dijkstra, all vertex pairs ------


def shapely_networkx_graph(obstacles, r):
    """A plain visibility graph: every vertex of the union of shapely-buffered obstacles, every
    pair tested with ``covers`` against the free polygon, networkx for the graph."""
    x0, y0, x1, y1 = ARENA_BOUNDS
    grown = shapely.unary_union([shapely.Polygon(p).buffer(r, quad_segs=8) for p in obstacles])
    free = shapely.box(x0 + r, y0 + r, x1 - r, y1 - r).difference(grown).buffer(1e-9)
    shapely.prepare(free)
    parts = getattr(free, "geoms", [free])
    rings = [np.asarray(g.coords)[:-1] for part in parts for g in (part.exterior, *part.interiors)]
    pts = np.concatenate(rings)
    i, j = np.triu_indices(len(pts), k=1)
    ok = shapely.covers(free, shapely.linestrings(np.stack([pts[i], pts[j]], axis=1)))
    graph = nx.Graph()
    for a, b in zip(i[ok].tolist(), j[ok].tolist()):
        graph.add_edge(a, b, weight=float(np.hypot(*(pts[a] - pts[b]))))
    return free, pts, graph


def shapely_networkx_distance(reference, start, goal, disc):
    """The shortest path to the disc on the reference graph, start and goal linked to every
    vertex they see."""
    free, pts, base = reference
    if np.hypot(*(np.asarray(start) - goal)) <= disc:
        return 0.0
    graph = base.copy()
    for name, p in (("s", start), ("g", goal)):
        seen = shapely.covers(
            free, shapely.linestrings(np.stack([np.broadcast_to(p, pts.shape), pts], 1))
        )
        for k in np.flatnonzero(seen).tolist():
            graph.add_edge(name, k, weight=float(np.hypot(*(pts[k] - p))))
    if shapely.covers(free, shapely.LineString([start, goal])):
        graph.add_edge("s", "g", weight=float(np.hypot(*(np.asarray(start) - goal))))
    return max(nx.dijkstra_path_length(graph, "s", "g") - disc, 0.0)


def dev_legs(scene, seed, preset="default", frame="odometry"):
    """The layout, radius, arrival radius and (true start, goal) of every leg that the scripted
    navigator drives in one dev episode."""
    env = gym.make("DiffDriveNav-v0", scene=scene, preset=preset, goal_frame=frame)
    obs, info = env.reset(seed=seed)
    base, ctrl = env.unwrapped, GoToGoal()
    start, legs, done = info["pose"][:2].copy(), [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(ctrl.predict(obs)[0])
        done = terminated or truncated
        if "arrival" in info:
            legs.append((start, base.goals[info["arrival"]["goal"]]))
            start = info["pose"][:2].copy()
    legs.append((start, base.goals[min(base.goal_index, base.num_goals - 1)]))  # unfinished
    return base.scene.obstacles, base.robot.bounding_radius, base.arrival_tolerance, legs


def check_legs(scene, seed, **kw):
    obstacles, r, disc, legs = dev_legs(scene, seed, **kw)
    key = (np.concatenate(obstacles).tobytes() if obstacles else b"", r)
    if key not in REFERENCES:  # the paper layout is the same in every episode: build it once
        REFERENCES[key] = shapely_networkx_graph(obstacles, r)
    reference = REFERENCES[key]
    outer, inner = FreeSpace(obstacles, r), FreeSpace(obstacles, r, outer=False)
    for start, goal in legs:
        if not outer.is_free(start)[0]:
            continue  # a start in collision: no collision-free path to compare
        mine = outer.distance_to_disc(start, goal, disc)
        lower = inner.distance_to_disc(start, goal, disc)
        theirs = shapely_networkx_distance(reference, start, goal, disc)
        assert lower <= mine + 1e-9 and mine - lower <= 1e-3 * mine  # the bracket: 0.1 %
        assert mine == pytest.approx(theirs, rel=5e-3), (scene, seed, start, goal)
    return len(legs)


@pytest.mark.parametrize(("scene", "seed"), [("paper", DEV_SEEDS[0]), ("clutter", DEV_SEEDS[1])])
def test_legs_agree_with_shapely_and_networkx(scene, seed):
    assert check_legs(scene, seed) >= 3


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["paper", "clutter"])
@pytest.mark.parametrize("preset", ["default", "realistic"])
def test_every_dev_leg_agrees_with_shapely_and_networkx(scene, preset):
    for seed in DEV_SEEDS:
        for frame in ("odometry", "true"):
            check_legs(scene, seed, preset=preset, frame=frame)
