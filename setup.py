"""ament_python packaging for tracker_planner."""

from glob import glob
import os

from setuptools import Extension, find_packages, setup

PACKAGE = 'tracker_planner'

# ROS executables (nodes) and commands, one console_scripts entry each.
NODES = [
    'sim_node', 'driver_node', 'target_node',
    'tracker_node', 'localizer_node', 'calibration_node',
    'planner_node', 'controller_node',
    'gui_node', 'recorder_node',
    'node_container',  # several of the nodes above in one process (trial.yaml containers)
]
COMMANDS = {
    'plan_offline': 'tracker_planner.commands.plan_offline:main',
    'evaluate': 'tracker_planner.commands.evaluate:main',
    'solve_optimal': 'tracker_planner.commands.solve_optimal:main',
    'run_trial': 'tracker_planner.commands.run_trial:main',
    'trial_report': 'tracker_planner.commands.trial_report:main',
    'render_scenario': 'tracker_planner.commands.render_scenario:main',
    'start_clock': 'tracker_planner.commands.start_clock:main',
}


def _data_tree(src):
    """Map every file under src to share/<pkg>/<its folder>, keeping the tree."""
    entries = {}
    for path in glob(os.path.join(src, '**', '*'), recursive=True):
        if os.path.isfile(path):
            dest = os.path.join('share', PACKAGE, os.path.dirname(path))
            entries.setdefault(dest, []).append(path)
    return sorted(entries.items())


# The offline DP's compiled kernel.  Optional: without a C compiler the build
# goes on and the planner falls back to its numba/numpy kernels with a one-line notice.
# -ffp-contract=off keeps the DP's backup and its policy replay equal bit for bit.
EXTENSIONS = [
    Extension('tracker_planner.offline._ckernel', ['tracker_planner/offline/_ckernel.c'],
              extra_compile_args=['-O3', '-ffp-contract=off'] if os.name == 'posix' else [],
              optional=True),
]


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    ext_modules=EXTENSIONS,
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ] + _data_tree('config'),
    install_requires=['setuptools', 'numpy', 'shapely>=2.0', 'pymunk>=6.6', 'pyyaml',
                      'rosbags>=0.10', 'matplotlib', 'scipy'],
    zip_safe=True,
    maintainer='tracker_planner maintainers',
    maintainer_email='maintainers@tracker-planner.invalid',
    description='Motion strategies for maintaining visibility of a moving target.',
    license='Apache-2.0',
    tests_require=['pytest'],
    # Optional: the Gymnasium environment (tracker_planner.gym, TrackerPlanner-v0).
    extras_require={'gym': ['gymnasium>=1.0']},
    entry_points={
        'console_scripts': [
            f'{name} = tracker_planner.nodes.{name}:main' for name in NODES
        ] + [f'{name} = {target}' for name, target in COMMANDS.items()],
    },
)
