"""evaluate --engine / --address: bad setups are one line and exit code 2."""

import socket
import sys
import threading

import pytest
from tracker_planner.commands import evaluate
from tracker_planner.errors import InputError
from tracker_planner.ray_engine import check_address

ARGS = ['default', '--strategies', 'chase', '--behaviours', 'random', '--trials', '1',
        '--duration', '1', '--perception', 'ideal', '--quiet']


def _closed_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]  # nothing listens there once closed


def _one_error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith('evaluate: error: ')
    assert 'Traceback' not in '\n'.join(err)
    return err[-1]


def test_ray_not_installed(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, 'ray', None)  # import ray raises ImportError
    assert evaluate.main([*ARGS, '--engine', 'ray']) == 2
    line = _one_error_line(capsys)
    assert 'Ray is not installed' in line and 'pip install .[ray]' in line


def test_unreachable_address(capsys):
    address = f'127.0.0.1:{_closed_port()}'
    assert evaluate.main([*ARGS, '--engine', 'ray', '--address', address]) == 2
    line = _one_error_line(capsys)
    assert f'--address {address}: cannot reach a Ray cluster there' in line


@pytest.mark.parametrize('reply', [b'', b'HTTP/1.1 400 Bad Request\r\n\r\n'])
def test_address_of_something_else(reply, capsys):
    # A listener that is no Ray head: silent, or another protocol (Ray would retry for
    # minutes there).
    with socket.socket() as server:
        server.bind(('127.0.0.1', 0))
        server.listen(1)
        address = f'127.0.0.1:{server.getsockname()[1]}'

        def answer():
            conn, _ = server.accept()
            with conn:
                conn.recv(64)
                if reply:
                    conn.sendall(reply)
                else:
                    done.wait(10)

        done = threading.Event()
        thread = threading.Thread(target=answer, daemon=True)
        thread.start()
        try:
            assert evaluate.main([*ARGS, '--engine', 'ray', '--address', address]) == 2
        finally:
            done.set()
            thread.join(10)
    assert 'something listens there, but not a Ray cluster' in _one_error_line(capsys)


@pytest.mark.parametrize('address', ['nohost', 'host:', ':6379', 'host:port'])
def test_malformed_address(address):
    with pytest.raises(InputError, match='expected HOST:PORT'):
        check_address(address)


def test_address_needs_the_ray_engine(capsys):
    assert evaluate.main([*ARGS, '--address', '127.0.0.1:6379']) == 2
    assert '--address: applies to --engine ray only' in _one_error_line(capsys)


def test_unknown_engine(capsys):
    with pytest.raises(SystemExit) as exc:
        evaluate.main([*ARGS, '--engine', 'dask'])
    assert exc.value.code == 2
    assert "invalid choice: 'dask'" in capsys.readouterr().err
