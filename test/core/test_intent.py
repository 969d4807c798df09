"""Intent inference: the destination posterior, its calibration and the predicted routes."""

import math

from bench.intent_calibration import score, synthetic_track, track_map
import numpy as np
import pytest
from tracker_planner import geometry
from tracker_planner.intent import (expected_calibration_error, IntentConfig, IntentModel,
                                    reliability_table, time_to_confidence)
from tracker_planner.scenario import scenario_from_dict

#: A 10 m x 6 m room, a wall in the middle with a gap at the top; destinations in the
#: three corners other than the start's.
ROOM = {
    'name': 'room', 'workspace': [10.0, 6.0],
    'obstacles': [[[4.8, 0.0], [5.2, 0.0], [5.2, 4.0], [4.8, 4.0]]],
    'observer': {'start': [1.0, 5.0], 'radius': 0.25, 'max_speed': 0.5},
    'target': {'start': [1.0, 1.0], 'radius': 0.25, 'max_speed': 0.65,
               'motion': {'type': 'goals', 'destinations': [[9.0, 1.0], [1.0, 5.0],
                                                            [9.0, 5.0]]}},
    'sensor': {'min_range': 0.3, 'max_range': 6.0}, 'stage_period': 0.5, 'stages': 10}


@pytest.fixture(scope='module')
def room():
    return scenario_from_dict(ROOM)


def _feed(model, points, dt=0.5):
    return np.array([model.update(p, k * dt).copy() for k, p in enumerate(points)])


def _line(a, b, step=0.3):
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = int(math.ceil(np.hypot(*(b - a)) / step))
    return [a + (b - a) * k / n for k in range(n + 1)]


def test_a_shortest_path_singles_out_its_destination(room):
    model = IntentModel(room)
    # up along the wall toward the gap: destinations 0 (through the gap) and 2 agree,
    # so the posterior splits between them; through the gap and down: destination 0
    path = _line((1.0, 1.0), (4.5, 4.5)) + _line((4.5, 4.5), (5.5, 4.5))[1:] \
        + _line((5.5, 4.5), (8.0, 1.5))[1:]
    post = _feed(model, path)
    assert post[-1, 0] > 0.9
    assert post[-1, :3].sum() + post[-1, 3] == pytest.approx(1.0)
    # before the split both through-the-gap destinations hold more than the one behind
    k = len(_line((1.0, 1.0), (4.5, 4.5))) - 1
    assert post[k, 0] > post[k, 1] and post[k, 2] > post[k, 1]


def test_turning_back_is_a_change_of_mind(room):
    model = IntentModel(room)
    post = _feed(model, _line((1.0, 1.0), (3.5, 3.5)) + _line((3.5, 3.5), (1.6, 4.4))[1:])
    assert int(np.argmax(post[-1, :3])) == 1


def test_a_meandering_target_is_undirected(room):
    rng = np.random.default_rng(3)
    x, pts, heading = np.array([2.5, 2.5]), [], 0.0
    for _ in range(60):
        heading += rng.uniform(-1.6, 1.6)
        nxt = x + 0.3 * np.array([math.cos(heading), math.sin(heading)])
        if geometry.points_free(room, 0.3, nxt[None])[0]:
            x = nxt
        pts.append(x.copy())
    post = _feed(IntentModel(room), pts)
    assert post[-20:, 3].mean() > 0.5
    assert IntentModel(room).credible(0.6) is None        # nothing credible at the start


def test_arrival_moves_the_mass_to_the_other_destinations(room):
    model = IntentModel(room)
    post = _feed(model, _line((1.0, 1.0), (1.0, 5.0)))
    assert post[:, 1].max() > 0.5           # heading there ...
    assert post[-1, 1] == 0.0                 # it has arrived: it will head elsewhere
    assert post[-1, 0] + post[-1, 2] == pytest.approx(1.0 - post[-1, 3])


def test_prediction_follows_free_shortest_paths_with_change_of_mind_weights(room):
    model = IntentModel(room)
    _feed(model, _line((1.0, 1.0), (4.0, 4.4)))
    pred = model.predict((4.0, 4.4), 12, 0.5, 0.6)
    assert pred.routes.shape == (4, 13, 2) and pred.weights.shape == (13, 4)
    np.testing.assert_allclose(pred.weights.sum(axis=1), 1.0)
    j = pred.most_likely()
    assert j in (0, 2)
    route = pred.routes[j]
    assert geometry.points_free(room, room.target.radius, route).all()
    steps = np.hypot(*np.diff(route, axis=0).T)
    assert np.all(steps <= 0.3 + 1e-6) and steps[:4].min() > 0.25   # 0.6 m/s x 0.5 s
    assert route[-1, 0] > 5.2                                    # through the gap
    # a chance per second of a change of mind: the leading route's weight decays
    assert pred.weights[-1, j] < pred.weights[0, j]
    # the undirected hypothesis holds the position
    np.testing.assert_allclose(pred.routes[3], np.repeat([[4.0, 4.4]], 13, axis=0))


def test_reliability_table_and_time_to_confidence():
    p = np.array([0.05, 0.15, 0.95, 0.92, 0.55])
    y = np.array([0, 1, 1, 0, 1])
    table = reliability_table(p, y, bins=10)
    assert [row[2] for row in table] == [1, 1, 0, 0, 0, 1, 0, 0, 0, 2]
    assert table[9][3] == pytest.approx(0.935) and table[9][4] == pytest.approx(0.5)
    assert expected_calibration_error(table) == pytest.approx(
        (0.05 + 0.85 + 0.45 + 2 * 0.435) / 5)
    t = np.arange(10) * 0.5
    assert time_to_confidence(t, np.linspace(0, 1, 10), 1.0, 5.0) == pytest.approx(3.5)
    assert math.isinf(time_to_confidence(t, np.zeros(10), 0.0, 5.0))


@pytest.fixture(scope='module')
def tracks():
    # maps and seeds the model was not fitted on (it was fitted on 9000-9011)
    return [synthetic_track(track_map(i, 9300), 9300 + i, 60.0) for i in range(3)]


def test_the_posterior_is_calibrated_on_goal_directed_tracks(tracks):
    result = score(tracks, IntentConfig())
    assert result['ece'] < 0.06
    for lo, hi, n, mean_p, freq in result['table']:
        if n >= 150:
            assert abs(mean_p - freq) < 0.15, (lo, hi, n, mean_p, freq)
    # sharper than the prior: log loss below the uniform one over five destinations
    assert result['log_loss'] < math.log(5)
    # most legs reach 0.9 on the true destination (given directed) before they end
    assert result['reached_directed'] > 0.4
    assert result['ttc_directed_median_s'] < 20.0
