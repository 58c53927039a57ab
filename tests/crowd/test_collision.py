"""crowd.PedestrianCollisions: the 0.3 m center-distance rule, python-fcl against the analytic check."""

import math

import numpy as np
import pytest

from crowd import BACKENDS, CollisionCheck, CrowdError, PedestrianCollisions


def analytic(agent_xy, pedestrian_xy):
    return np.hypot(*(np.asarray(pedestrian_xy) - agent_xy).T)


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_pedestrians_means_no_collision_and_infinite_distance(backend):
    checker = PedestrianCollisions(backend=backend)
    checker.update([1.0, 2.0], np.zeros((0, 2)))
    result = checker.check()
    assert isinstance(result, CollisionCheck)
    assert result.collided is False and result.min_center_distance == math.inf
    assert result.center_distances.shape == (0,)


def test_fcl_agrees_with_the_analytic_center_distance_on_random_configurations():
    rng = np.random.default_rng(0)
    fast, reference = PedestrianCollisions(), PedestrianCollisions(backend="fcl")
    assert reference.pedestrian_radius == pytest.approx(0.12)
    collisions = 0
    for trial in range(300):
        n = int(rng.integers(0, 20))
        agent = rng.uniform(-20, 20, 2)
        peds = agent + rng.uniform(-1.5, 1.5, (n, 2))
        for checker in (fast, reference):
            checker.update(agent, peds)
        a, r = fast.check(), reference.check()
        truth = analytic(agent, peds)
        np.testing.assert_allclose(r.center_distances, truth, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.center_distances, truth, rtol=0, atol=1e-12)
        assert r.min_center_distance == pytest.approx(a.min_center_distance, abs=1e-9)
        if n and abs(truth.min() - 0.3) > 1e-6:  # away from touching, the flags agree
            assert a.collided == r.collided == bool(truth.min() <= 0.3)
        collisions += a.collided
    assert 20 < collisions < 280  # both outcomes were exercised


def test_the_rule_is_the_2d_center_distance_at_or_below_0_3_m():
    for backend in BACKENDS:
        checker = PedestrianCollisions(backend=backend)
        checker.update([0.0, 0.0], [[0.3 - 1e-4, 0.0], [5.0, 5.0]])
        assert checker.check().collided
        checker.update([0.0, 0.0], [[0.0, 0.3 + 1e-4]])
        assert not checker.check().collided
    exact = PedestrianCollisions()
    exact.update([0.0, 0.0], [[0.3, 0.0]])
    assert exact.check().collided  # "within 0.3 m" includes 0.3


def test_other_agent_radii_keep_the_same_center_distance_rule():
    rng = np.random.default_rng(1)
    agent, peds = np.zeros(2), rng.uniform(-1, 1, (30, 2))
    results = []
    for radius, height in ((0.18, 0.8), (0.05, 0.3), (0.25, 2.0)):
        checker = PedestrianCollisions(agent_radius=radius, agent_height=height, backend="fcl")
        checker.update(agent, peds)
        results.append(checker.check().center_distances)
    np.testing.assert_allclose(results[1], results[0], atol=1e-9)
    np.testing.assert_allclose(results[2], results[0], atol=1e-9)


def test_fcl_bodies_are_allocated_once_per_episode():
    checker = PedestrianCollisions(backend="fcl")
    checker.reset(5)
    bodies = checker._fcl.pedestrians
    rng = np.random.default_rng(2)
    for _ in range(10):
        checker.update(rng.uniform(0, 5, 2), rng.uniform(0, 5, (5, 2)))
        checker.check()
    assert checker._fcl.pedestrians is bodies and checker.count == 5
    checker.update([0.0, 0.0], np.ones((7, 2)))  # another count: a new episode's bodies
    assert checker.count == 7 and len(checker._fcl.pedestrians) == 7


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"agent_radius": 0.3}, "below collision_distance"),
        ({"agent_radius": -0.1}, "agent_radius"),
        ({"collision_distance": float("inf")}, "collision_distance"),
        ({"agent_height": "tall"}, "agent_height"),
        ({"backend": "bullet"}, r"PedestrianCollisions.backend: expected one of \['analytic', 'fcl'\], got 'bullet'"),
    ],
)
def test_bad_settings_raise(kwargs, message):
    with pytest.raises(CrowdError, match=message):
        PedestrianCollisions(**kwargs)


def test_bad_poses_raise():
    checker = PedestrianCollisions()
    with pytest.raises(CrowdError, match=r"\(2,\)"):
        checker.update([0.0, 0.0, 0.0], np.zeros((1, 2)))
    with pytest.raises(CrowdError, match=r"\(n, 2\)"):
        checker.update([0.0, 0.0], np.zeros((2, 3)))
    with pytest.raises(CrowdError, match="finite"):
        checker.update([0.0, 0.0], [[np.nan, 0.0]])
    # float64 arrays take the per-step path (no conversion): still checked
    with pytest.raises(CrowdError, match="agent_xy must be finite"):
        checker.update(np.array([np.inf, 0.0]), np.zeros((1, 2)))
    with pytest.raises(CrowdError, match="pedestrian_xy must be finite"):
        checker.update(np.zeros(2), np.array([[0.0, np.nan]]))
    with pytest.raises(CrowdError, match=r"\(2,\)"):
        checker.update(np.zeros(3), np.zeros((1, 2)))
    with pytest.raises(CrowdError, match=r"\(n, 2\)"):
        checker.update(np.zeros(2), np.zeros((2, 3)))
    with pytest.raises(CrowdError, match="count"):
        checker.reset(-1)
