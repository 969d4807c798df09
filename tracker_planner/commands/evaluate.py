"""
evaluate: strategies x target behaviours x scenarios x seeds, in-process, in parallel.

Usage::

    evaluate --suite config/suites/default.yaml --markdown
    evaluate default --strategies chase,max_escape_time --trials 3 --seed 1 --json out.json

Each trial runs in process, without DDS (see tracker_planner.evaluation), in one of
two perception modes (``--perception``):

- ``camera`` (the default): the whole system as the nodes run it, in one process: the
  simulator's camera image and scan and its odometry noise, the drivers' limits, and the
  localizer, tracker, planner and controller steps on the nodes' schedule. A trial here
  is the same trial as ``run_trial`` over DDS with the same scenario, seed and duration.
- ``ideal``: the fast model: ground-truth perception (``--noise`` adds position noise
  and missed detections), one decision per stage period, no camera or drivers; about
  five times faster, and an upper bound rather than a prediction of the nodes.

Teams (paper Sec. 5): a scenario with an ``observers:`` list runs its team, and
``--observers K`` (or a suite's ``observers:``, an int or a mapping of strategy names
and ``default`` to sizes) cuts the team to K or adds observers at free starts seeded
by the trial. A team's strategy is a team strategy (``team_cover``, ...) or a single
one that every member runs on its own; the target counts as visible when at least one
member sees it, and a team's rows are labelled with its size (``team_cover x2``).

Trials are spread over the cores (``--jobs``, default all) with a progress bar on
stderr.  Output per strategy x behaviour: visible fraction (mean, 95% CI), mean time
to first loss, mean observer-target distance, decision time p50/p99.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
from pathlib import Path
import sys
import time
from typing import Any, Optional, Sequence

from tracker_planner import mapgen
from tracker_planner.cli import ArgumentParser, command, positive_float, positive_int
from tracker_planner.errors import InputError
from tracker_planner.evaluation import (BEHAVIOURS, PERCEPTION_MODES, PerceptionNoise,
                                        run_trial, summarise, TrialResult, TrialSpec)
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario, Scenario
from tracker_planner.strategies import check_params
import yaml

DEFAULT_STRATEGIES = ('chase', 'max_probability', 'max_escape_time')
#: Behaviours run when neither the suite nor --behaviours names them.
DEFAULT_BEHAVIOURS = ('random', 'evasive', 'waypoints')
_SUITE_KEYS = {'name', 'duration_s', 'control_period_s', 'trials', 'seed', 'strategies',
               'behaviours', 'target_speed_mps', 'perception', 'scenarios', 'strategy_params',
               'target_speed_ratio', 'observers'}


def _fail(path: str, fld: str, problem: str) -> None:
    raise InputError(f'{path}: {fld}: {problem}')


def _resolve(entry: str, base: Path) -> Path:
    for cand in (base / entry, Path(entry)):
        if cand.is_file():
            return cand
    try:
        return resolve_scenario(entry)
    except (FileNotFoundError, OSError):
        raise InputError(f'scenario {entry!r} not found (as a path, relative to '
                         f'{base}, or under config/scenarios/)') from None


def load_suite(path: str) -> dict[str, Any]:
    """Load and validate a suite YAML file; scenarios become (label, Scenario) pairs."""
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f'{path}: cannot read suite ({type(exc).__name__})') from None
    except yaml.YAMLError:
        raise InputError(f'{path}: malformed YAML') from None
    if not isinstance(data, dict):
        _fail(path, '', 'a suite must be a mapping')
    unknown = set(data) - _SUITE_KEYS
    if unknown:
        _fail(path, sorted(unknown)[0], f'unknown key (known: {", ".join(sorted(_SUITE_KEYS))})')
    base = Path(path).resolve().parent
    scenarios: list[tuple[str, Scenario]] = []
    raw = data.get('scenarios')
    if not isinstance(raw, list) or not raw:
        _fail(path, 'scenarios', 'must be a non-empty list')
    for i, entry in enumerate(raw):
        if isinstance(entry, str):
            sc = load_scenario(_resolve(entry, base))
            scenarios.append((sc.name, sc))
        elif isinstance(entry, dict) and set(entry) == {'random_maps'}:
            spec = entry['random_maps'] or {}
            if not isinstance(spec, dict):
                _fail(path, f'scenarios[{i}].random_maps', 'must be a mapping')
            opts = dict(spec)
            count, seed = opts.pop('count', 20), opts.pop('seed', 0)
            style = opts.pop('style', 'clutter')
            if not isinstance(count, int) or not 1 <= count <= 1000:
                _fail(path, f'scenarios[{i}].random_maps.count', 'must be an int in [1, 1000]')
            if style not in mapgen.STYLES:
                _fail(path, f'scenarios[{i}].random_maps.style',
                      f'unknown style {style!r} (known: {", ".join(mapgen.STYLES)})')
            try:
                for k in range(count):
                    sc = mapgen.generate(style, int(seed) + k, **opts)
                    scenarios.append((sc.name, sc))
            except (TypeError, ValueError) as exc:
                _fail(path, f'scenarios[{i}].random_maps', str(exc))
        else:
            _fail(path, f'scenarios[{i}]', 'must be a scenario name/path or {random_maps: {...}}')
    out = {'name': str(data.get('name', Path(path).stem)), 'scenarios': scenarios}
    for key, default, kind in (('duration_s', 40.0, float), ('control_period_s', 0.1, float),
                               ('trials', 1, int), ('seed', 0, int)):
        value = data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 \
                and key != 'seed' or not math.isfinite(value):
            _fail(path, key, f'must be a positive number, got {value!r}')
        out[key] = kind(value)
    out['strategies'] = _names(data.get('strategies', list(DEFAULT_STRATEGIES)), path,
                               'strategies')
    out['behaviours'] = _names(data.get('behaviours', list(DEFAULT_BEHAVIOURS)), path,
                               'behaviours')
    vt = data.get('target_speed_mps')
    if vt is not None and (isinstance(vt, bool) or not isinstance(vt, (int, float))
                           or not 0 < vt < 1e3):
        _fail(path, 'target_speed_mps', f'must be null (= observer max speed) or > 0, got {vt!r}')
    out['target_speed_mps'] = vt
    out['target_speed_ratio'] = _ratio(data.get('target_speed_ratio'), f'{path}: '
                                       'target_speed_ratio')
    pn = data.get('perception') or {}
    try:
        out['noise'] = PerceptionNoise(**pn)
    except TypeError as exc:
        _fail(path, 'perception', str(exc))
    out['observers'] = _observers(data.get('observers'), f'{path}: observers')
    sp = data.get('strategy_params') or {}
    if not isinstance(sp, dict) or not all(isinstance(v, dict) for v in sp.values()):
        _fail(path, 'strategy_params', 'must map strategy names to parameter mappings')
    out['strategy_params'] = sp
    return out


def _ratio(value, where: str) -> Optional[float]:
    """Return a target speed ratio (None: not set); InputError naming ``where`` if bad."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not 0 < value <= 100:
        raise InputError(f'{where}: must be a number in (0, 100] (times the observer '
                         f'max speed), got {value!r}')
    return float(value)


def _observers(value, where: str) -> dict[str, int]:
    """
    Return the team sizes: ``{'default': K, <strategy>: K, ...}`` (0 = the scenario's team).

    A suite gives an int (every strategy) or a mapping of strategy names (and
    ``default``) to sizes; InputError naming ``where`` when bad.
    """
    if value is None:
        return {'default': 0}
    raw = value if isinstance(value, dict) else {'default': value}
    out = {'default': 0}
    for name, k in raw.items():
        if not isinstance(name, str) or isinstance(k, bool) or not isinstance(k, int) \
                or not 1 <= k <= 16:
            raise InputError(f'{where}: team sizes must be integers in [1, 16] (an int, or '
                             f'a mapping of strategy names and default), got {value!r}')
        out[name] = int(k)
    return out


def _names(value, path: str, fld: str) -> list[str]:
    if isinstance(value, str):
        value = [v for v in value.split(',') if v]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        _fail(path, fld, 'must be a non-empty list of names')
    return list(value)


def _check_names(strategies: Sequence[str], behaviours: Sequence[str],
                 strategy_params: Optional[dict] = None) -> None:
    for s in strategies:
        try:
            # Built-ins, entry points and module:attr plugins (imported and checked here,
            # before any trial), with the suite's parameters for them.
            check_params(s, dict((strategy_params or {}).get(s) or {}))
        except InputError as exc:
            raise InputError(f'--strategies: {exc}') from None
    for b in behaviours:
        if b not in BEHAVIOURS:
            raise InputError(f'--behaviours: unknown behaviour {b!r} '
                             f'(known: {", ".join(BEHAVIOURS)})')


def _work(spec: TrialSpec) -> TrialResult:
    return run_trial(spec, clock=time.perf_counter)


def _progress(done: int, total: int, start: float) -> None:
    width = 30
    fill = int(width * done / max(total, 1))
    rate = done / max(time.monotonic() - start, 1e-9)
    eta = (total - done) / rate if rate > 0 else math.inf
    sys.stderr.write(f'\r[{"#" * fill}{"." * (width - fill)}] {done}/{total} trials '
                     f'eta {eta:5.0f} s ')
    sys.stderr.flush()


#: Start method of the trial workers on POSIX. forkserver: a worker forks from a clean
#: single-threaded server that imported the evaluation modules once (a fork of the
#: caller would copy whatever threads and locks it holds); spawn elsewhere.
START_METHOD = 'forkserver'
#: Imported once by the fork server, so a worker starts with them loaded.
_PRELOAD = ['tracker_planner.evaluation', 'tracker_planner.loop.system',
            'tracker_planner.strategies']


def _pool_context():
    if os.name != 'posix':
        return multiprocessing.get_context('spawn')
    ctx = multiprocessing.get_context(START_METHOD)
    if START_METHOD == 'forkserver':
        ctx.set_forkserver_preload(_PRELOAD)
    return ctx


def run_specs(specs: Sequence[TrialSpec], jobs: int, progress: bool = True) -> list:
    """Run trials (in a process pool when jobs > 1) and return results in spec order."""
    start = time.monotonic()
    results: list[Optional[TrialResult]] = [None] * len(specs)
    if jobs <= 1:
        for i, s in enumerate(specs):
            results[i] = _work(s)
            if progress:
                _progress(i + 1, len(specs), start)
    else:
        with _pool_context().Pool(jobs) as pool:
            for n, (i, r) in enumerate(pool.imap_unordered(_indexed, enumerate(specs)), 1):
                results[i] = r
                if progress:
                    _progress(n, len(specs), start)
    if progress:
        sys.stderr.write('\n')
    return results


def _indexed(item):
    i, spec = item
    return i, _work(spec)


def _fmt(x: float, digits: int = 2) -> str:
    return 'n/a' if not math.isfinite(x) else f'{x:.{digits}f}'


def table(summaries, markdown: bool) -> str:
    """Format the summaries as a markdown or plain-text table."""
    head = ['strategy', 'behaviour', 'n', 'visible % (95% CI)', 'first loss s',
            'distance m', 'decide p50 ms', 'decide p99 ms']
    rows = []
    for s in summaries:
        rows.append([s.strategy, s.behaviour, str(s.n),
                     f'{100 * s.visible_mean:.1f} [{100 * s.visible_lo:.1f}, '
                     f'{100 * s.visible_hi:.1f}]', _fmt(s.first_loss_s, 1),
                     _fmt(s.distance_m), _fmt(s.decision_p50_ms), _fmt(s.decision_p99_ms)])
    if markdown:
        lines = ['| ' + ' | '.join(head) + ' |', '|' + '|'.join(['---'] * len(head)) + '|']
        lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
        return '\n'.join(lines)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    fmt = '  '.join(f'{{:<{w}}}' for w in widths)
    return '\n'.join([fmt.format(*head)] + [fmt.format(*r) for r in rows])


def plot(summaries, path: str) -> None:
    """Write a bar chart of visible fraction with 95% CIs per strategy and behaviour."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    strategies = list(dict.fromkeys(s.strategy for s in summaries))
    behaviours = list(dict.fromkeys(s.behaviour for s in summaries))
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(strategies), 3.6))
    w = 0.8 / max(1, len(behaviours))
    for j, b in enumerate(behaviours):
        xs, ms, errs = [], [], [[], []]
        for i, st in enumerate(strategies):
            for s in summaries:
                if s.strategy == st and s.behaviour == b:
                    xs.append(i + (j - (len(behaviours) - 1) / 2) * w)
                    ms.append(100 * s.visible_mean)
                    errs[0].append(100 * (s.visible_mean - s.visible_lo))
                    errs[1].append(100 * (s.visible_hi - s.visible_mean))
        ax.bar(xs, ms, w, yerr=np.array(errs), capsize=2, label=b)
    ax.set_xticks(range(len(strategies)))
    ax.set_xticklabels(strategies, rotation=20, ha='right', fontsize=8)
    ax.set_ylabel('target visible (%)')
    ax.set_ylim(0, 100)
    ax.legend(fontsize=8, ncol=len(behaviours))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@command
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the evaluation and print the table."""
    p = ArgumentParser(prog='evaluate', description=__doc__.split('\n\n')[0])
    p.add_argument('scenarios', nargs='*', help='scenario names or paths (instead of --suite)')
    p.add_argument('--suite', help='suite YAML (config/suites/default.yaml)')
    p.add_argument('--strategies', help='comma-separated strategy names (overrides the suite): '
                   'built-in, plugin entry points or module:attr')
    p.add_argument('--behaviours', help='comma-separated: random,evasive,waypoints,goals')
    p.add_argument('--trials', type=positive_int, help='seeds per scenario x behaviour')
    p.add_argument('--seed', type=int, help='base seed (trial seeds are seed, seed+1, ...)')
    p.add_argument('--duration', type=positive_float, help='trial duration in s')
    p.add_argument('--target-speed-ratio', type=float, metavar='R',
                   help="target speed bound = R x the observer's max speed, per scenario "
                        "(overrides the suite's target speed)")
    p.add_argument('--observers', type=positive_int, metavar='K',
                   help="team size for every strategy: the scenario's team cut to K or "
                        'extended with observers at free starts seeded by the trial '
                        "(overrides the suite's observers)")
    p.add_argument('--perception', choices=PERCEPTION_MODES, default='camera',
                   help="camera: the nodes' perception, planning and control on their "
                        'schedule (default); ideal: the fast ground-truth model')
    p.add_argument('--noise', type=float, metavar='SIGMA_M',
                   help='ideal perception noise: position std (m); misses at 10%% when > 0')
    p.add_argument('--jobs', type=positive_int, default=os.cpu_count() or 1,
                   help='worker processes (default: all cores)')
    p.add_argument('--json', metavar='PATH',
                   help='write per-trial results and the summary as JSON (- = stdout)')
    p.add_argument('--markdown', action='store_true', help='print a markdown table')
    p.add_argument('--png', metavar='PATH', help='also write a bar chart')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    args = p.parse_args(argv)
    if bool(args.suite) == bool(args.scenarios):
        raise InputError('give either --suite FILE or scenario names, not both / neither')
    if args.suite:
        suite = load_suite(args.suite)
    else:
        suite = {'name': 'cli', 'scenarios': [], 'duration_s': 40.0, 'control_period_s': 0.1,
                 'trials': 1, 'seed': 0, 'strategies': list(DEFAULT_STRATEGIES),
                 'behaviours': list(DEFAULT_BEHAVIOURS), 'target_speed_mps': None,
                 'target_speed_ratio': None, 'observers': {'default': 0},
                 'noise': PerceptionNoise(), 'strategy_params': {}}
        for entry in args.scenarios:
            sc = load_scenario(_resolve(entry, Path.cwd()))
            suite['scenarios'].append((sc.name, sc))
    if args.strategies:
        suite['strategies'] = _names(args.strategies, '--strategies', 'value')
    if args.behaviours:
        suite['behaviours'] = _names(args.behaviours, '--behaviours', 'value')
    for key, val in (('trials', args.trials), ('seed', args.seed),
                     ('duration_s', args.duration)):
        if val is not None:
            suite[key] = val
    if args.target_speed_ratio is not None:
        suite['target_speed_ratio'] = _ratio(args.target_speed_ratio, '--target-speed-ratio')
    if args.observers is not None:
        suite['observers'] = {'default': args.observers}
    if args.noise is not None:
        if not 0 <= args.noise < 10:
            raise InputError(f'--noise: must be in [0, 10) m, got {args.noise}')
        suite['noise'] = PerceptionNoise(args.noise, 0.1 if args.noise > 0 else 0.0)
    if args.perception == 'camera' and suite['noise'] != PerceptionNoise():
        raise InputError("--noise / the suite's perception noise applies to --perception "
                         "ideal only (camera perception has the simulator's noise)")
    _check_names(suite['strategies'], suite['behaviours'], suite['strategy_params'])
    specs = []
    for si, (label, sc) in enumerate(suite['scenarios']):
        for beh in suite['behaviours']:
            for k in range(suite['trials']):
                seed = suite['seed'] + 1000 * si + k
                for strat in suite['strategies']:
                    params = tuple(sorted(suite['strategy_params'].get(strat, {}).items()))
                    specs.append(TrialSpec(
                        strat, beh, sc, seed, duration_s=suite['duration_s'],
                        control_period_s=suite['control_period_s'],
                        target_speed_mps=suite['target_speed_mps'],
                        target_speed_ratio=suite['target_speed_ratio'],
                        observers=suite['observers'].get(strat,
                                                         suite['observers']['default']),
                        noise=suite['noise'], strategy_params=params,
                        perception=args.perception,
                        scenario_label=label))
    sys.stderr.write(f'evaluate: {len(specs)} {args.perception} trials '
                     f'({len(suite["strategies"])} strategies x '
                     f'{len(suite["behaviours"])} behaviours x {len(suite["scenarios"])} '
                     f'scenarios x {suite["trials"]} seeds), {suite["duration_s"]:g} s each, '
                     f'{args.jobs} jobs\n')
    results = run_specs(specs, args.jobs, progress=not args.quiet)
    summaries = summarise(results)
    print(table(summaries, args.markdown))
    if args.json:
        payload = {'suite': suite['name'], 'duration_s': suite['duration_s'],
                   'perception': args.perception,
                   'summary': [s.__dict__ for s in summaries],
                   'trials': [dict(r.__dict__, decision_times_s=None) for r in results]}
        text = json.dumps(payload, indent=1, default=float)
        if args.json == '-':
            print(text)
        else:
            Path(args.json).write_text(text + '\n', encoding='utf-8')
    if args.png:
        plot(summaries, args.png)
    return 0


if __name__ == '__main__':
    sys.exit(main())
