"""ament_python package definition for snakeboard_gaits."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'snakeboard_gaits'

# One line per executable: `ros2 run snakeboard_gaits <name>` and `.venv/bin/<name>`.
# python-can already owns `can_bridge` in a venv's bin/, hence `can_bridge_node`.
CONSOLE_SCRIPTS = [
    'simulate_gait = snakeboard_gaits.tools.simulate_gait:main',
    'plot_gait = snakeboard_gaits.tools.plot_gait:main',
    'list_gaits = snakeboard_gaits.tools.list_gaits:main',
    'recorder = snakeboard_gaits.nodes.recorder:main',
    'record_experiment = snakeboard_gaits.tools.record_experiment:main',
    'analyze_experiment = snakeboard_gaits.tools.analyze_experiment:main',
    'identify_model = snakeboard_gaits.tools.identify_model:main',
    'run_experiment = snakeboard_gaits.tools.run_experiment:main',
    'gait_generator = snakeboard_gaits.nodes.gait_generator:main',
    'estimator = snakeboard_gaits.nodes.estimator:main',
    'plant_sim = snakeboard_gaits.nodes.plant_sim:main',
    'can_bridge_node = snakeboard_gaits.nodes.can_bridge:main',
    'motor_sim = snakeboard_gaits.tools.motor_sim:main',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'benchmarks']),
    package_data={'snakeboard_gaits.drives': ['data/*.eds']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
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
