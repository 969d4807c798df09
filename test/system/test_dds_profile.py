"""The shipped Fast DDS profile: a node process reads it, and it parses without an error."""

import os
from pathlib import Path
import subprocess
import sys

from tracker_planner.resources import config_path
from tracker_planner.trial.wiring import dds_env, DDS_PROFILE_VARS

NODE = ('import rclpy; rclpy.init(); n = rclpy.create_node("profile_probe"); '
        'n.destroy_node(); rclpy.shutdown(); print("node ok")')


def _start_node(profile: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in DDS_PROFILE_VARS}
    env.update({var: profile for var in DDS_PROFILE_VARS})
    return subprocess.run([sys.executable, '-c', NODE], capture_output=True, text=True,
                          env=env, timeout=60)


def test_node_starts_with_the_shipped_profile_without_parser_errors():
    profile = dds_env({})[DDS_PROFILE_VARS[0]]
    res = _start_node(profile)
    out = res.stdout + res.stderr  # Fast DDS logs to stdout
    assert res.returncode == 0 and 'node ok' in res.stdout, out
    assert 'XMLPARSER' not in out and 'Error' not in out, out


def test_fast_dds_really_reads_the_profile_file(tmp_path):
    """A copy with one bad value is refused by Fast DDS's parser: the variables are read."""
    text = Path(config_path('fastdds.xml')).read_text()
    bad = tmp_path / 'bad.xml'
    assert '<leaseDuration><sec>3</sec>' in text
    bad.write_text(text.replace('<leaseDuration><sec>3</sec>', '<leaseDuration><sec>x</sec>'))
    res = _start_node(str(bad))
    out = res.stdout + res.stderr
    assert 'XMLPARSER' in out and str(bad) in out, out
