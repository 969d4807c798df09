"""
Property-based fuzzing of every command's arguments (bad input).

Each command's parser is captured (by intercepting ``parse_known_args``), its
options classified (flag, number, choice, string/path), and hypothesis draws
argument lists that always contain at least one value that is certainly bad
(NaN for a number, an unknown choice, a malformed scenario file, a missing bag
folder, an unknown option) mixed with odd-but-maybe-valid values (inf, -1, 0,
1e308, empty strings, folders, binary files). The command must answer with
exactly one line ``<prog>: error: ...`` on stderr and exit code 2: no
traceback and no hang (each call runs under an alarm). Mains are called
in-process for speed; a few go through the real console scripts.
"""

import argparse
import contextlib
import importlib
import io
import os
import signal
import subprocess
import sys
import types

from conftest import REPO
from hypothesis import given, HealthCheck, settings, strategies as st
import pytest
from tracker_planner import cli

COMMANDS = ['plan_offline', 'evaluate', 'solve_optimal', 'run_trial', 'trial_report',
            'render_scenario', 'start_clock']
#: Commands whose arguments are not fuzzed, and why (each has a bad-input test of its own).
NOT_FUZZED = {'start_clock': 'its one option is a file path: test_start_clock_bad_config'}
CALL_TIMEOUT_S = 30
EXAMPLES = 25
BIN = os.path.join(os.path.dirname(sys.executable))


class _Captured(Exception):
    def __init__(self, parser):
        super().__init__('parser captured')
        self.parser = parser


class _Hang(Exception):
    pass


def _load_main(name):
    return importlib.import_module(f'tracker_planner.commands.{name}').main


def capture_parser(main):
    """Return the ArgumentParser that ``main`` builds, without running the command."""
    original = argparse.ArgumentParser.parse_known_args

    def grab(self, args=None, namespace=None):
        raise _Captured(self)

    argparse.ArgumentParser.parse_known_args = grab
    try:
        main([])
    except _Captured as captured:
        return captured.parser
    except SystemExit:
        pass
    finally:
        argparse.ArgumentParser.parse_known_args = original
    raise AssertionError('the command never parsed its arguments')


def _kind(action):
    if action.nargs == 0:
        return 'flag'
    if action.choices is not None:
        return 'choice'
    t = action.type
    if t in (float, cli.positive_float) or getattr(t, '__name__', '').endswith('float'):
        return 'float'
    if t in (int, cli.positive_int) or getattr(t, '__name__', '').endswith('int'):
        return 'int'
    return 'str'


def describe(parser):
    """List (option string or None for positionals, kind, dest) of a parser's actions."""
    out = []
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            continue
        opt = action.option_strings[-1] if action.option_strings else None
        out.append((opt, _kind(action), action.dest, action.required or opt is None))
    return out


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """Bad and odd input files shared by every example."""
    base = tmp_path_factory.mktemp('fuzzcmd')
    paths = {}
    for name, content in [('malformed.yaml', b'name: [\n'), ('binary.yaml', b'\xff\xfe\x00'),
                          ('nan.yaml', b'name: x\nworkspace: [.nan, 1]\nobserver: {}\n'
                                       b'target: {}\n'),
                          ('list.yaml', b'- 1\n- 2\n'), ('empty.yaml', b''),
                          ('degenerate.yaml', _degenerate_scenario())]:
        (base / name).write_bytes(content)
        paths[name] = str(base / name)
    (base / 'emptydir').mkdir()
    paths['emptydir'] = str(base / 'emptydir')
    junk = base / 'junkbag'
    junk.mkdir()
    (junk / 'metadata.yaml').write_text('rosbag2_bagfile_information: [')
    (junk / 'junkbag_0.mcap').write_bytes(b'not an mcap file')
    paths['junkbag'] = str(junk)
    paths['missing'] = str(base / 'does' / 'not' / 'exist')
    paths['base'] = str(base)
    return paths


def _degenerate_scenario():
    return (b'name: d\nworkspace: [10, 10]\nobstacles: [[[1, 1], [2, 2], [3, 3]]]\n'
            b'observer: {start: [5, 5], max_speed: 1}\n'
            b'target: {max_speed: 1, motion: {type: waypoints, speed: 1, points: [[6, 6]]}}\n')


def _certainly_bad(kind, dest, files):
    """Values this option must reject (empty when none is certain)."""
    if kind == 'float':
        return ['nan', 'NaN', 'abc', '--', '1e999x', '0x']
    if kind == 'int':
        return ['nan', 'abc', '1.5', '1e999', '']
    if kind == 'choice':
        return ['no-such-choice', '']
    if 'scenario' in dest:
        return [files[k] for k in ('malformed.yaml', 'binary.yaml', 'nan.yaml', 'list.yaml',
                                   'empty.yaml', 'degenerate.yaml', 'missing', 'emptydir')]
    if 'bag' in dest:
        return [files['missing'], files['emptydir'], files['junkbag'], files['nan.yaml']]
    if dest in ('policy', 'plan', 'input', 'table'):
        return [files['missing'], files['malformed.yaml'], files['binary.yaml']]
    return []


def _odd(kind, files):
    """Values that are odd but may be valid; the command must not crash on them."""
    if kind in ('float', 'int'):
        return ['inf', '-inf', '-1', '0', '1e308', '-1e308', '1e-320', '9' * 30, '1e9']
    if kind == 'choice':
        return ['no-such-choice']
    return ['', ' ', files['emptydir'], files['binary.yaml'], files['missing'], '\x7f',
            '-', 'a' * 300]


def _argv_strategy(spec, files, out_dir):
    """Strategy of argument lists that always hold at least one certainly bad value."""
    poisonable = [(opt, kind, dest) for opt, kind, dest, _ in spec
                  if _certainly_bad(kind, dest, files)]
    poisons = st.sampled_from(poisonable).flatmap(
        lambda p: st.sampled_from(_certainly_bad(p[1], p[2], files)).map(lambda v: (p, v)))
    poisons = st.one_of(poisons, st.just(((None, 'unknown', '--no-such-option'), None)))

    def build(draw_poison, extras):
        (popt, pkind, pdest), pvalue = draw_poison
        argv, positional = [], []
        for (opt, kind, dest, required), odd in zip(spec, extras):
            if dest == pdest:
                value = pvalue
            elif odd is not None:
                value = odd
            elif 'out' in dest and kind == 'str':
                value = os.path.join(out_dir, 'new_out_dir')
            elif kind == 'flag':
                continue
            elif required:
                value = files['missing'] if kind == 'str' else '1'
            else:
                continue
            if kind == 'flag':
                argv.append(opt)
            elif opt is None:
                positional.append(value)
            else:
                argv += [opt, value]
        if pdest == '--no-such-option':
            argv.append('--no-such-option')
        return argv + ['--'] + positional if positional else argv

    extras = st.tuples(*[st.one_of(st.none(), st.sampled_from(_odd(kind, files)))
                         if kind != 'flag' else st.sampled_from([None, 'on'])
                         for _, kind, _, _ in spec])
    return st.builds(build, poisons, extras)


def run_in_process(main, argv):
    """Call main(argv) under an alarm; return (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()

    def alarm(signum, frame):
        raise _Hang(f'no answer within {CALL_TIMEOUT_S} s for {argv!r}')

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(CALL_TIMEOUT_S)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(argv))
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, out.getvalue(), err.getvalue()


def assert_clear_error(prog, argv, code, stderr):
    """
    Check for one error line ``prog: error: ...`` last on stderr, exit code 2, no traceback.

    Progress lines (``prog: ...``) may come before it; nothing else may.
    """
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert 'Traceback' not in stderr, f'{prog} {argv!r} gave a traceback:\n{stderr}'
    assert code == cli.EXIT_BAD_INPUT, f'{prog} {argv!r} exited {code}; stderr:\n{stderr}'
    assert lines, f'{prog} {argv!r} exited 2 silently'
    errors = [line for line in lines if line.startswith(f'{prog}: error: ')]
    assert errors == [lines[-1]], f'{prog} {argv!r}: not one final error line:\n{stderr}'
    stray = [line for line in lines if not line.startswith(f'{prog}: ')]
    assert not stray, f'{prog} {argv!r} wrote lines that are not its own:\n{stderr}'


@pytest.mark.timeout(120)
@pytest.mark.parametrize('name', [c for c in COMMANDS if c not in NOT_FUZZED])
def test_fuzz_command_arguments(name, files, tmp_path):
    main = _load_main(name)
    parser = capture_parser(main)
    assert isinstance(parser, cli.ArgumentParser), f'{name} must use tracker_planner.cli'
    spec = describe(parser)

    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(argv=_argv_strategy(spec, files, str(tmp_path)))
    def check(argv):
        code, _, stderr = run_in_process(main, argv)
        assert_clear_error(name, argv, code, stderr)
        assert not os.path.exists(os.path.join(str(tmp_path), 'new_out_dir')), \
            f'{name} {argv!r} created its output folder before rejecting bad input'

    check()


@pytest.mark.parametrize('name', COMMANDS)
def test_help_exits_zero(name):
    main = _load_main(name)
    code, stdout, stderr = run_in_process(main, ['--help'])
    assert code == 0 and 'usage' in stdout.lower() and not stderr


def _first_numeric_option(spec):
    for opt, kind, _, _ in spec:
        if opt and kind in ('float', 'int'):
            return opt
    return None


@pytest.mark.timeout(120)
@pytest.mark.parametrize('name', COMMANDS)
def test_console_script_one_line_no_traceback(name, files):
    """Through the real entry point: an unknown option and a NaN, each one line, exit 2."""
    main = _load_main(name)
    exe = os.path.join(BIN, name)
    assert os.path.exists(exe), f'{exe} is not installed (a console_scripts entry of setup.py)'
    cases = [['--no-such-option']]
    numeric = _first_numeric_option(describe(capture_parser(main)))
    if numeric:
        cases.append([numeric, 'nan'])
    spec = describe(capture_parser(main))
    for opt, _, dest, _ in spec:
        if 'scenario' in dest and opt:
            cases.append([opt, files['malformed.yaml']])
            break
    for argv in cases:
        proc = subprocess.run([exe] + argv, capture_output=True, text=True, timeout=60,
                              cwd=files['base'])
        assert_clear_error(name, argv, proc.returncode, proc.stderr)


# ------------------------------------------------------------------ the fuzzer can fail

def _buggy_main_factory():
    """Build a command that forgets to reject NaN (a traceback escapes)."""
    @cli.command
    def main(argv=None):
        parser = cli.ArgumentParser(prog='buggy')
        parser.add_argument('--rate', type=float, default=1.0)
        args = parser.parse_args(argv)
        if not args.rate == args.rate:
            raise ValueError('nan slipped through')
        return 0
    main.__module__ = 'tracker_planner.commands.buggy'
    return main


def test_fuzzer_detects_a_buggy_command(files, tmp_path):
    main = _buggy_main_factory()
    spec = describe(capture_parser(main))
    assert spec == [('--rate', 'float', 'rate', False)]
    with pytest.raises(ValueError):
        run_in_process(main, ['--rate', 'nan'])
    code, _, stderr = run_in_process(main, ['--rate', 'abc'])
    assert_clear_error('buggy', ['--rate', 'abc'], code, stderr)
    with pytest.raises(AssertionError):
        assert_clear_error('buggy', ['--rate', 'nan'], 1, 'Traceback ...\nValueError\n')


@pytest.mark.parametrize('text', [None, 'nodes: 3\n', ':: not yaml [\n'])
def test_start_clock_bad_config(text, tmp_path):
    path = tmp_path / 'trial.yaml'
    if text is not None:
        path.write_text(text)
    code, _, stderr = run_in_process(_load_main('start_clock'), ['--config', str(path)])
    assert_clear_error('start_clock', ['--config', str(path)], code, stderr)
    assert code == 2 and 'trial.yaml' in stderr


def test_commands_package_is_a_namespace_we_can_scan():
    """Every command module that exists is in COMMANDS (so new ones get fuzzed)."""
    folder = os.path.join(REPO, 'tracker_planner', 'commands')
    names = {f[:-3] for f in os.listdir(folder) if f.endswith('.py') and f != '__init__.py'}
    helpers = {n for n in names if n.startswith('_')}
    unknown = names - helpers - set(COMMANDS)
    mods = [importlib.import_module(f'tracker_planner.commands.{n}') for n in unknown]
    unknown = {m.__name__ for m in mods
               if isinstance(getattr(m, 'main', None), types.FunctionType)
               and hasattr(m.main, '__wrapped__')}
    assert not unknown, f'commands not fuzzed yet: {sorted(unknown)}'


# ------------------------------------------------- semantic probes (found by fuzzing)

PROBES = [
    ('solve_optimal', ['default', '--resolution', '1e-9', '--no-plot']),
    ('solve_optimal', ['default', '--discount', '1.5', '--no-plot']),
    ('solve_optimal', ['default', '--motion-cost', 'nan', '--no-plot']),
    ('plan_offline', ['fig3a', '--resolution', '1e-6']),
    ('plan_offline', ['default']),
    ('plan_offline', ['fig3a', '--headings', '100000000']),
    ('render_scenario', ['default', '--point', '100', '100']),
    ('render_scenario', ['default', '--point', 'nan', '1']),
    ('render_scenario', ['default', '--out', '/proc/nope/x.png']),
    ('run_trial', ['--domain-id', '500']),
    ('run_trial', ['--strategy', 'nope']),
    ('run_trial', ['--config', '/nonexistent/trial.yaml']),
    ('run_trial', ['--real-time-factor', '1e308', '--duration', 'inf']),
    ('trial_report', ['--no-plot', '--', '/nonexistent/bag']),
    ('evaluate', ['--trials', '0']),
    ('evaluate', ['--strategies', 'nope']),
    ('evaluate', ['default', '--target-speed-ratio', '-1']),
    ('evaluate', ['default', '--target-speed-ratio', 'nan']),
    ('evaluate', ['default', '--behaviours', 'goals,nope']),
]


@pytest.mark.parametrize('name,argv', PROBES, ids=[' '.join([n] + a) for n, a in PROBES])
def test_semantic_probe(name, argv, tmp_path):
    main = _load_main(name)
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        code, _, stderr = run_in_process(main, argv)
    finally:
        os.chdir(cwd)
    assert_clear_error(name, argv, code, stderr)


@pytest.mark.parametrize('metadata', [
    'rosbag2_bagfile_information: [\n', '{}\n', '- 1\n',
    'rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths: [x.mcap]\n',
    'rosbag2_bagfile_information:\n  version: 9\n'])
def test_trial_report_damaged_metadata(metadata, tmp_path):
    main = _load_main('trial_report')
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text(metadata)
    (bag / 'x.mcap').write_bytes(b'\x89MCAP0\r\n' + b'\0' * 20)
    argv = ['--no-plot', str(bag)]
    code, _, stderr = run_in_process(main, argv)
    assert_clear_error('trial_report', argv, code, stderr)
