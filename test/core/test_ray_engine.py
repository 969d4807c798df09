"""The Ray engine's bookkeeping, on a stand-in for the ray module (no cluster)."""

import sys
import types

import pytest
from tracker_planner import ray_engine


class _TaskError(Exception):
    def __init__(self, cause):
        super().__init__(str(cause))
        self.cause = cause


class _Ref:
    def __init__(self, fn, args):
        self.fn, self.args = fn, args


class FakeRay(types.ModuleType):
    """Runs a task when its result is fetched; hands back the newest ready one first."""

    def __init__(self):
        super().__init__('ray')
        self.exceptions = types.SimpleNamespace(
            RayTaskError=_TaskError, WorkerCrashedError=type('WorkerCrashed', (Exception,), {}),
            NodeDiedError=type('NodeDied', (Exception,), {}))
        self.initialized = False
        self.in_flight = self.max_in_flight = 0
        self.options = None

    def is_initialized(self):
        return self.initialized

    def init(self, **kwargs):
        self.initialized = True

    def shutdown(self):
        self.initialized = False

    def cluster_resources(self):
        return {'CPU': 0.0}

    def put(self, value):
        return value

    def remote(self, **options):
        self.options = options
        fake = self

        def wrap(fn):
            def submit(*args):
                fake.in_flight += 1
                fake.max_in_flight = max(fake.max_in_flight, fake.in_flight)
                return _Ref(fn, args)
            return types.SimpleNamespace(remote=submit)
        return wrap

    def wait(self, refs, num_returns=1):
        return refs[-num_returns:], refs[:-num_returns]

    def get(self, ref):
        self.in_flight -= 1
        try:
            return ref.fn(*ref.args)
        except ValueError as exc:
            raise _TaskError(exc) from None


@pytest.fixture
def fake_ray(monkeypatch):
    fake = FakeRay()
    monkeypatch.setitem(sys.modules, 'ray', fake)
    monkeypatch.setattr(ray_engine, 'MIN_IN_FLIGHT', 3)
    return fake


def _square(x):
    if x < 0:
        raise ValueError(f'negative: {x}')
    return x * x


def test_every_item_once_with_a_bounded_window(fake_ray):
    out = list(ray_engine.imap_unordered(_square, range(10), num_cpus=2))
    assert sorted(out) == [x * x for x in range(10)]
    assert out != sorted(out)  # the completion order, not the items' order
    assert fake_ray.max_in_flight == 3 and fake_ray.in_flight == 0
    assert fake_ray.options == {'num_cpus': 1, 'max_retries': ray_engine.MAX_RETRIES,
                                'retry_exceptions': False}
    assert not fake_ray.initialized  # the cluster it started is shut down


def test_an_error_of_the_work_is_raised_as_itself(fake_ray):
    with pytest.raises(ValueError, match='negative: -1'):
        list(ray_engine.imap_unordered(_square, [2, -1, 3]))
    assert not fake_ray.initialized


def test_a_running_ray_is_used_and_left_running(fake_ray):
    fake_ray.initialized = True
    assert list(ray_engine.imap_unordered(_square, [3])) == [9]
    assert fake_ray.initialized
