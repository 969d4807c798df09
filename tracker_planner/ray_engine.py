"""
Run independent work items as Ray tasks: ``evaluate --engine ray``'s engine.

``imap_unordered(func, items, address=None, num_cpus=None)`` is the Ray counterpart of
``multiprocessing.Pool.imap_unordered``: one Ray task per item (at most
``MIN_IN_FLIGHT`` or four per cluster CPU in flight), ``func(item)`` results yielded as
they complete. ``func`` must be a module-level function of an installed
package (Ray pickles it by reference), so every node of the cluster needs the same
package installed.

- Where: ``address`` connects to a running cluster (``ray.init(address=...)``:
  ``HOST:PORT`` of the head's GCS, ``auto``, or ``ray://HOST:PORT`` for Ray Client,
  which needs ``ray[client]``);
  without it a private local cluster of ``num_cpus`` CPUs is started on the loopback
  interface and stopped at the end. When Ray is already initialised in this process,
  that connection is used and left open.
- Warm workers: Ray keeps its worker processes between tasks, so a worker imports the
  package and compiles its kernels once, and the per-process caches (visibility
  geometry, grids, keyed by the scenario) serve every later task on the same map.
  Results never depend on them: the same item gives the same result in a fresh
  process or a warm one.
- Fault tolerance: a task whose worker process dies (killed, out of memory, its node
  lost) is run again by Ray, up to ``MAX_RETRIES`` times, so the sweep loses no
  result; an exception raised by ``func`` itself is not retried (the same item would
  raise again) and is raised here.

Bad setup is an :class:`~tracker_planner.errors.InputError` (one line, exit code 2 in
a command): Ray not installed, or an address where no cluster answers.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
import secrets
import socket
import sys
from typing import Any, Callable, Iterable, Iterator, Optional

from tracker_planner.errors import InputError

#: Times Ray runs a task again after its worker process died.
MAX_RETRIES = 5
#: Tasks in flight at most: this, or four per CPU of the cluster when that is more (a
#: sweep of 10^5 trials is not handed to Ray at once, and ray.wait stays cheap).
MIN_IN_FLIGHT = 256
#: Seconds to wait for a TCP connection to ``--address`` before giving up.
CONNECT_TIMEOUT_S = 5.0
#: Test hook of the fault-tolerance test only: ``INDEX:PATH`` makes the worker that
#: runs item INDEX exit at once (as a killed worker would) unless the file PATH
#: exists, which it creates first: the first attempt dies, the retry runs.
CRASH_ONCE_ENV = '_TRACKER_PLANNER_RAY_CRASH_ONCE'


def _import_ray():
    try:
        import ray
    except ImportError:
        raise InputError('--engine ray: Ray is not installed (pip install .[ray], '
                         'or pip install ray)') from None
    return ray


#: An HTTP/2 client's first bytes: the connection preface and an empty SETTINGS frame.
_H2_HELLO = b'PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n' + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
_LOOPBACK = ('localhost', '::1')


def _split(address: str) -> tuple[str, int]:
    host, sep, port = address.split('://', 1)[-1].rpartition(':')
    host = host.strip('[]')
    if not sep or not host or not port.isdigit():
        raise InputError(f'--address {address!r}: expected HOST:PORT (the GCS port of '
                         'the head node, 6379 by default), auto, or ray://HOST:PORT')
    return host, int(port)


def _is_loopback(host: str) -> bool:
    return host in _LOOPBACK or host.startswith('127.')


def check_address(address: str) -> None:
    """
    Raise InputError unless a gRPC server (a Ray head) answers at ``HOST:PORT``.

    Ray itself would retry for minutes on an address where nothing or something else
    listens; this check takes at most ``CONNECT_TIMEOUT_S`` (twice). A TLS cluster
    (``RAY_USE_TLS``) is only checked for a TCP listener.
    """
    if address == 'auto':
        return
    host, port = _split(address)
    try:
        with socket.create_connection((host, port), CONNECT_TIMEOUT_S) as conn:
            if os.environ.get('RAY_USE_TLS', '0').lower() in ('0', 'false', ''):
                conn.settimeout(CONNECT_TIMEOUT_S)
                conn.sendall(_H2_HELLO)
                try:
                    head = conn.recv(9)
                except socket.timeout:
                    head = b''
                # A gRPC server's first frame is its SETTINGS frame (type 4).
                if len(head) < 4 or head[3] != 4:
                    raise InputError(f'--address {address}: something listens there, but '
                                     'not a Ray cluster (no gRPC answer)')
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(f'--address {address}: cannot reach a Ray cluster there '
                         f'({reason}); start one with `ray start --head` on that '
                         'machine') from None


def connect(address: Optional[str], num_cpus: Optional[int]) -> bool:
    """Initialise Ray (cluster at ``address``, else a local one); True if it was done here."""
    if address:
        check_address(address)
        if address != 'auto' and _is_loopback(_split(address)[0]):
            # A cluster of this machine's loopback interface (ray start --node-ip-address
            # 127.0.0.1 ...): without this, Ray would dial this node's network address.
            os.environ.setdefault('RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER', '0')
    elif 'ray' not in sys.modules:
        # A private cluster: on the loopback interface (its processes talk to one
        # another only; Ray reads this when imported), without usage reports (no
        # traffic out), with token authentication by a token of its own (none saved
        # in ~/.ray). The caller's own settings win.
        os.environ.setdefault('RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER', '0')
        os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')
        if 'RAY_AUTH_MODE' not in os.environ and 'RAY_AUTH_TOKEN' not in os.environ:
            os.environ['RAY_AUTH_MODE'] = 'token'
            os.environ['RAY_AUTH_TOKEN'] = secrets.token_hex(32)
    ray = _import_ray()
    if ray.is_initialized():
        return False
    # Workers' own output stays in the cluster's logs (session_latest/logs under the
    # Ray temp dir): forwarded, it would mix into the table or the JSON on stdout.
    common = {'logging_level': logging.WARNING, 'include_dashboard': False,
              'log_to_driver': False}
    if not address:
        ray.init(num_cpus=num_cpus, **common)
        return True
    try:
        ray.init(address=address, **common)
    except (ConnectionError, TimeoutError, ValueError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f'--address {address}: cannot connect to a Ray cluster '
                         f'({first})') from None
    return True


def cluster_cpus() -> int:
    """Return the CPUs of the connected cluster."""
    return int(_import_ray().cluster_resources().get('CPU', 0))


def _maybe_crash(hook: str, index: int) -> None:
    target, _, marker = hook.partition(':')
    if target == str(index) and marker:
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.close(fd)
        os._exit(1)


def _call(func: Callable[[Any], Any], index: int, item: Any) -> Any:
    hook = os.environ.get(CRASH_ONCE_ENV)
    if hook:
        _maybe_crash(hook, index)
    return func(item)


def imap_unordered(func: Callable[[Any], Any], items: Iterable[Any],
                   address: Optional[str] = None,
                   num_cpus: Optional[int] = None) -> Iterator[Any]:
    """Yield ``func(item)`` for every item, as the Ray tasks complete (any order)."""
    owned = connect(address, num_cpus)
    # Ray's driver prints the cluster's notices (a worker died, ...) on stdout, which
    # holds the caller's results (evaluate's table or JSON): they go to stderr instead.
    with contextlib.redirect_stdout(sys.stderr):
        yield from _run(func, items, owned)


def _run(func, items, owned: bool):
    import ray
    try:
        task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(_call)
        func_ref = ray.put(func)
        todo = enumerate(items)
        window = max(MIN_IN_FLIGHT, 4 * cluster_cpus())
        pending: dict = {}

        def submit() -> None:
            for i, item in itertools.islice(todo, window - len(pending)):
                pending[task.remote(func_ref, i, item)] = i

        submit()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                index = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    # The work's own exception (an InputError stays one line in a
                    # command), chained to Ray's, which holds the worker's traceback.
                    if exc.cause is not None:
                        raise exc.cause from exc
                    raise
                except (ray.exceptions.WorkerCrashedError,
                        ray.exceptions.NodeDiedError) as exc:
                    raise RuntimeError(f'work item {index}: its worker died '
                                       f'{MAX_RETRIES + 1} times ({type(exc).__name__})'
                                       ) from None
                yield result
            submit()
    finally:
        if owned:
            ray.shutdown()
