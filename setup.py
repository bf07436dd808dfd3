"""ament_python package definition for snakeboard_gaits."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'snakeboard_gaits'

# One line per executable: `ros2 run snakeboard_gaits <name>` and `.venv/bin/<name>`; console.PROGRAMS
# says which module each runs (after installing the Ctrl-C handling, before the imports).
# python-can already owns `can_bridge` in a venv's bin/, hence `can_bridge_node`.
CONSOLE_SCRIPTS = [
    'simulate_gait = snakeboard_gaits.console:simulate_gait',
    'plot_gait = snakeboard_gaits.console:plot_gait',
    'list_gaits = snakeboard_gaits.console:list_gaits',
    'reachable_set = snakeboard_gaits.console:reachable_set',
    'plan_motion = snakeboard_gaits.console:plan_motion',
    'recorder = snakeboard_gaits.console:recorder',
    'record_experiment = snakeboard_gaits.console:record_experiment',
    'analyze_experiment = snakeboard_gaits.console:analyze_experiment',
    'animate_experiment = snakeboard_gaits.console:animate_experiment',
    'identify_model = snakeboard_gaits.console:identify_model',
    'run_experiment = snakeboard_gaits.console:run_experiment',
    'gait_generator = snakeboard_gaits.console:gait_generator',
    'estimator = snakeboard_gaits.console:estimator',
    'motion_planner = snakeboard_gaits.console:motion_planner',
    'plant_sim = snakeboard_gaits.console:plant_sim',
    'board_visualizer = snakeboard_gaits.console:board_visualizer',
    'can_bridge_node = snakeboard_gaits.console:can_bridge_node',
    'motor_sim = snakeboard_gaits.console:motor_sim',
    'can_remote_server = snakeboard_gaits.console:can_remote_server',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'benchmarks']),
    package_data={'snakeboard_gaits.drives': ['data/*.eds']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.rviz') + glob('config/*.xml')),
        ('share/' + PACKAGE + '/urdf', glob('urdf/*.urdf')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='snakeboard_gaits maintainers',
    maintainer_email='snakeboard@example.org',
    description='Gaits, reduced-model estimation and a CAN bridge for the variable inertia snakeboard.',
    license='BSD-3-Clause',
    tests_require=['pytest'],
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
)
