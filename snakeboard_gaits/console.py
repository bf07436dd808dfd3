"""The console scripts (``ros2 run snakeboard_gaits <name>``, ``.venv/bin/<name>``).

Each installs the stop-request handlers of :mod:`snakeboard_gaits.shutdown` before it imports its
program (the imports take seconds: numba kernels, rclpy, sympy), so Ctrl-C at any moment is a clean
stop with exit status 0, never a KeyboardInterrupt traceback.
"""
import faulthandler
import importlib
import os
import signal
import sys

from snakeboard_gaits import shutdown

# Console script -> (module whose main() it runs, interruptible: a computation a signal aborts, rather
# than a process that records the request and runs its own cleanup).
PROGRAMS = {
    'simulate_gait': ('snakeboard_gaits.tools.simulate_gait', True),
    'plot_gait': ('snakeboard_gaits.tools.plot_gait', True),
    'list_gaits': ('snakeboard_gaits.tools.list_gaits', True),
    'reachable_set': ('snakeboard_gaits.tools.reachable_set', True),
    'plan_motion': ('snakeboard_gaits.tools.plan_motion', True),
    'analyze_experiment': ('snakeboard_gaits.tools.analyze_experiment', True),
    'animate_experiment': ('snakeboard_gaits.tools.animate_experiment', True),
    'identify_model': ('snakeboard_gaits.tools.identify_model', True),
    'recorder': ('snakeboard_gaits.nodes.recorder', False),
    'record_experiment': ('snakeboard_gaits.tools.record_experiment', False),
    'run_experiment': ('snakeboard_gaits.tools.run_experiment', True),
    'gait_generator': ('snakeboard_gaits.nodes.gait_generator', False),
    'estimator': ('snakeboard_gaits.nodes.estimator', False),
    'motion_planner': ('snakeboard_gaits.nodes.motion_planner', False),
    'plant_sim': ('snakeboard_gaits.nodes.plant_sim', False),
    'board_visualizer': ('snakeboard_gaits.nodes.board_visualizer', False),
    'can_bridge_node': ('snakeboard_gaits.nodes.can_bridge', False),
    'motor_sim': ('snakeboard_gaits.tools.motor_sim', False),
    'can_remote_server': ('snakeboard_gaits.drives.remote_bus', False),
}


def run_program(name):
    """Run program ``name`` of :data:`PROGRAMS`; returns its exit status (0 after a requested stop)."""
    module, interruptible = PROGRAMS[name]
    shutdown.install(interruptible)
    # `kill -USR1 <pid>`: every thread's stack on stderr, for a process that seems stuck
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    program = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else name
    try:
        main = importlib.import_module(module).main
        if shutdown.requested():
            return shutdown.stopped(program)
        return main()
    except KeyboardInterrupt:
        return shutdown.stopped(program)
    finally:
        shutdown.ignore_from_now_on()


def _entry(name):
    def entry():
        sys.exit(run_program(name))
    entry.__name__ = entry.__qualname__ = name
    entry.__doc__ = f'Console script {name}: runs {PROGRAMS[name][0]}.main().'
    return entry


globals().update({name: _entry(name) for name in PROGRAMS})
