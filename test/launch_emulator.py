"""A stand-in for ``ros2 launch PACKAGE FILE name:=value ...``: launch and launch_ros are not
installable here, so this runs the package's launch files with the semantics of Jazzy's.

What it reproduces, because the package's behaviour depends on it (launch 3.4 / launch_ros 0.26):

- ``Node``: the command line ``<prefix>/lib/<pkg>/<exe> [arguments] --ros-args -r __node:=NAME
  [-r __ns:=NS] --params-file F ...`` with the ``parameters`` in order: a path as it is, a dict
  (nested keys joined with '.') written to a temporary file under ``/**`` unless both name and
  namespace are given (then under ``/NS/NAME``); a substitution value becomes ``yaml.safe_load`` of
  its text (``'true'`` -> bool, ``'1000000'`` -> int), a plain Python string stays that string
  (launch_ros's normalize_parameter_dict dumps it to YAML and loads it back: a URDF stays a URDF);
- launch arguments: ``DeclareLaunchArgument`` defaults, ``name:=value`` from the command line,
  ``IncludeLaunchDescription(launch_arguments=...)``; ``IfCondition`` / ``UnlessCondition`` (true/false/1/0,
  any case; anything else is an error); ``OpaqueFunction``; ``RegisterEventHandler(OnProcessIO(...))``
  with the output as bytes; ``ExecuteProcess`` command substitutions; ``LogInfo`` (a line from the
  ``launch.user`` logger);
- processes share launch's process group; an exit is reported as launch does ("process has finished
  cleanly" for status 0, else "process has died [pid, exit code N, ...]");
- shutdown on SIGINT or SIGTERM to this process (Ctrl-C in a terminal reaches the whole group first):
  SIGINT to every process still running, SIGTERM after ``sigterm_timeout`` (5 s), SIGKILL after
  ``sigkill_timeout`` (5 s more); the launch ends when every process has.

Anything else a launch file imports from launch or launch_ros fails loudly (AttributeError /
ImportError): the launch files stay within what is emulated here. Run as
``python launch_emulator.py PACKAGE FILE [name:=value ...]`` with the package's install on
``AMENT_PREFIX_PATH``; the test helper :class:`EmulatedLaunch` does that.
"""
import os
import re
import runpy
import signal
import subprocess
import sys
import tempfile
import threading
import time
import types
from pathlib import Path

import yaml

from snakeboard_gaits.config import flatten      # nested keys joined with '.', as launch_ros does

SIGTERM_TIMEOUT = 5.0
SIGKILL_TIMEOUT = 5.0
UNSPECIFIED = '<unspecified>'


# ---- substitutions ---------------------------------------------------------------------------------
def perform(context, value):
    """Text of a substitution, a string or a list of them (launch's perform_substitutions)."""
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return ''.join(perform(context, v) for v in value)
    return value.perform(context)


class Substitution:
    def perform(self, context):
        raise NotImplementedError


class TextSubstitution(Substitution):
    def __init__(self, *, text):
        self.text = text

    def perform(self, context):
        return self.text


class LaunchConfiguration(Substitution):
    def __init__(self, variable_name, default=None):
        self.name, self.default = variable_name, default

    def perform(self, context):
        if self.name in context.configurations:
            return context.configurations[self.name]
        if self.default is not None:
            return perform(context, self.default)
        raise KeyError(f"launch configuration '{self.name}' does not exist")


class PathJoinSubstitution(Substitution):
    def __init__(self, substitutions):
        self.parts = substitutions

    def perform(self, context):
        return os.path.join(*(perform(context, p) for p in self.parts))


class FindPackagePrefix(Substitution):
    def __init__(self, package):
        self.package = package

    def perform(self, context):
        from ament_index_python.packages import get_package_prefix
        return get_package_prefix(perform(context, self.package))


class FindPackageShare(FindPackagePrefix):
    def perform(self, context):
        from ament_index_python.packages import get_package_share_directory
        return get_package_share_directory(perform(context, self.package))


# ---- conditions ------------------------------------------------------------------------------------
def _truth(text):
    lowered = text.strip().lower()
    if lowered in ('true', '1'):
        return True
    if lowered in ('false', '0'):
        return False
    raise ValueError(f"invalid condition value {text!r}: expected 'true', 'false', '1' or '0'")


class IfCondition:
    def __init__(self, predicate_expression):
        self.expression = predicate_expression

    def evaluate(self, context):
        return _truth(perform(context, self.expression))


class UnlessCondition(IfCondition):
    def evaluate(self, context):
        return not super().evaluate(context)


# ---- actions ---------------------------------------------------------------------------------------
class Action:
    def __init__(self, condition=None):
        self.condition = condition

    def visit(self, context):
        if self.condition is None or self.condition.evaluate(context):
            return self.execute(context)
        return None

    def execute(self, context):
        raise NotImplementedError


class LaunchDescription:
    def __init__(self, initial_entities=None):
        self.entities = list(initial_entities or [])

    def add_action(self, action):
        self.entities.append(action)

    def visit(self, context):
        return self.entities


class DeclareLaunchArgument(Action):
    def __init__(self, name, default_value=None, description='', choices=None, **kwargs):
        super().__init__(**kwargs)
        self.name, self.default_value, self.choices = name, default_value, choices

    def execute(self, context):
        if self.name not in context.configurations:
            if self.default_value is None:
                raise RuntimeError(f"required launch argument '{self.name}' was not provided")
            context.configurations[self.name] = perform(context, self.default_value)
        if self.choices is not None and context.configurations[self.name] not in self.choices:
            raise RuntimeError(f"argument '{self.name}': {context.configurations[self.name]!r} not in {self.choices}")


class OpaqueFunction(Action):
    def __init__(self, *, function, args=None, kwargs=None, **action_kwargs):
        super().__init__(**action_kwargs)
        self.function, self.args, self.kwargs = function, args or [], kwargs or {}

    def execute(self, context):
        return self.function(context, *self.args, **self.kwargs)


class PythonLaunchDescriptionSource:
    def __init__(self, launch_file_path):
        self.path = launch_file_path

    def description(self, context):
        return load_description(perform(context, self.path))


class IncludeLaunchDescription(Action):
    def __init__(self, launch_description_source, *, launch_arguments=None, **kwargs):
        super().__init__(**kwargs)
        self.source, self.arguments = launch_description_source, list(launch_arguments or [])

    def execute(self, context):
        for name, value in self.arguments:
            context.configurations[perform(context, name)] = perform(context, value)
        return [self.source.description(context)]


class LogInfo(Action):
    def __init__(self, *, msg, **kwargs):
        super().__init__(**kwargs)
        self.msg = msg

    def execute(self, context):
        context.launcher.log('INFO', 'launch.user', perform(context, self.msg))


class OnProcessIO:
    def __init__(self, *, target_action=None, on_stdin=None, on_stdout=None, on_stderr=None):
        self.target, self.on_stdout, self.on_stderr = target_action, on_stdout, on_stderr


class ProcessIO:
    """The event an OnProcessIO handler receives (``text`` is bytes, as in launch)."""

    def __init__(self, action, text, fd):
        self.action, self.text, self.from_stdout, self.from_stderr = action, text, fd == 1, fd == 2


class RegisterEventHandler(Action):
    def __init__(self, event_handler, **kwargs):
        super().__init__(**kwargs)
        self.handler = event_handler

    def execute(self, context):
        context.io_handlers.append(self.handler)


class ExecuteProcess(Action):
    def __init__(self, *, cmd, name=None, output='log', additional_env=None, sigterm_timeout=None,
                 sigkill_timeout=None, **kwargs):
        super().__init__(**kwargs)
        self.cmd, self.name, self.additional_env = list(cmd), name, additional_env or {}

    def command(self, context):
        return [perform(context, part) for part in self.cmd]

    def execute(self, context):
        context.launcher.start(self, self.command(context), self.name)


def _parameter_value(context, value):
    """launch_ros's evaluation: substitutions become yaml.safe_load of their text; plain values (a
    Python string too: launch_ros's yaml.dump then yaml.safe_load gives it back) stay as they are."""
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)) and value and not isinstance(value[0], Substitution):
        return [_parameter_value(context, v) for v in value]
    loaded = yaml.safe_load(perform(context, value))
    return '' if loaded is None else loaded


class Node(ExecuteProcess):
    def __init__(self, *, executable, package=None, name=None, namespace=None, parameters=None,
                 remappings=None, arguments=None, ros_arguments=None, exec_name=None, **kwargs):
        super().__init__(cmd=[], name=exec_name, **kwargs)
        self.package, self.executable, self.node_name, self.namespace = package, executable, name, namespace
        self.parameters, self.remappings = list(parameters or []), list(remappings or [])
        self.arguments, self.ros_arguments = list(arguments or []), list(ros_arguments or [])

    def command(self, context):
        executable = perform(context, self.executable)
        if self.package is not None:
            prefix = FindPackagePrefix(self.package).perform(context)
            executable = os.path.join(prefix, 'lib', perform(context, self.package), executable)
        cmd = [executable] + [perform(context, a) for a in self.arguments]
        if self.ros_arguments:
            cmd += ['--ros-args'] + [perform(context, a) for a in self.ros_arguments]
        cmd += ['--ros-args']
        name = perform(context, self.node_name) if self.node_name is not None else UNSPECIFIED
        if self.node_name is not None:
            cmd += ['-r', f'__node:={name}']
        namespace = UNSPECIFIED
        if self.namespace is not None:
            namespace = '/' + perform(context, self.namespace).strip('/')
            cmd += ['-r', f'__ns:={namespace}']
        fully_specified = UNSPECIFIED not in (name, namespace)
        section = f'{namespace.rstrip("/")}/{name}' if fully_specified else '/**'
        for params in self.parameters:
            if isinstance(params, dict):
                values = {key: _parameter_value(context, value) for key, value in flatten(params).items()}
                with tempfile.NamedTemporaryFile('w', prefix='launch_params_', suffix='.yaml', delete=False) as f:
                    yaml.dump({section: {'ros__parameters': values}}, f, default_flow_style=False)
                    context.temporary_files.append(f.name)
                    cmd += ['--params-file', f.name]
            else:
                cmd += ['--params-file', perform(context, params)]
        for source, target in self.remappings:
            cmd += ['-r', f'{perform(context, source)}:={perform(context, target)}']
        return cmd


# ---- the fake modules ------------------------------------------------------------------------------
MODULES = {
    'launch': {'LaunchDescription': LaunchDescription, 'Substitution': Substitution},
    'launch.actions': {c.__name__: c for c in (DeclareLaunchArgument, ExecuteProcess, IncludeLaunchDescription,
                                               LogInfo, OpaqueFunction, RegisterEventHandler)},
    'launch.conditions': {'IfCondition': IfCondition, 'UnlessCondition': UnlessCondition},
    'launch.event_handlers': {'OnProcessIO': OnProcessIO},
    'launch.launch_description_sources': {'PythonLaunchDescriptionSource': PythonLaunchDescriptionSource},
    'launch.substitutions': {c.__name__: c for c in (LaunchConfiguration, PathJoinSubstitution,
                                                     TextSubstitution)},
    'launch_ros': {},
    'launch_ros.actions': {'Node': Node},
    'launch_ros.substitutions': {'FindPackagePrefix': FindPackagePrefix, 'FindPackageShare': FindPackageShare},
}


def install_fake_modules():
    for name, attributes in MODULES.items():
        module = types.ModuleType(name)
        module.__dict__.update(attributes)
        sys.modules[name] = module


def load_description(path):
    return runpy.run_path(str(path))['generate_launch_description']()


# ---- running ---------------------------------------------------------------------------------------
class Context:
    def __init__(self, launcher, configurations):
        self.launcher, self.configurations = launcher, dict(configurations)
        self.io_handlers, self.temporary_files = [], []


class Launcher:
    """Starts the processes, relays their output, runs IO handlers, shuts everything down."""

    def __init__(self):
        self.processes = []            # (label, Popen)
        self.lock = threading.RLock()
        self.context = None
        self._counts = {}
        self.stopping = threading.Event()

    def log(self, level, who, text):
        print(f'[{level}] [{who}]: {text}', flush=True)

    def start(self, action, cmd, name):
        base = name if name else os.path.basename(cmd[0])
        self._counts[base] = self._counts.get(base, 0) + 1
        label = f'{base}-{self._counts[base]}'
        env = {**os.environ, **self.context_env(action)}
        process = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        self.log('INFO', label, f'process started with pid [{process.pid}]')
        with self.lock:
            self.processes.append((label, process))
        for fd, stream in ((1, process.stdout), (2, process.stderr)):
            threading.Thread(target=self._relay, args=(action, label, stream, fd), daemon=True).start()
        threading.Thread(target=self._watch, args=(label, process, cmd), daemon=True).start()

    def context_env(self, action):
        return {str(k): str(v) for k, v in getattr(action, 'additional_env', {}).items()}

    def _relay(self, action, label, stream, fd):
        for line in iter(stream.readline, b''):
            sys.stdout.write(f'[{label}] {line.decode(errors="replace")}')
            sys.stdout.flush()
            for handler in list(self.context.io_handlers):
                callback = handler.on_stdout if fd == 1 else handler.on_stderr
                if callback is not None and handler.target is action and not self.stopping.is_set():
                    with self.lock:
                        self.run_entities(callback(ProcessIO(action, line, fd)))

    def _watch(self, label, process, cmd):
        code = process.wait()
        if code == 0:
            self.log('INFO', label, f'process has finished cleanly [pid {process.pid}]')
        else:
            self.log('ERROR', label, f"process has died [pid {process.pid}, exit code {code}, cmd '{' '.join(cmd)}'].")

    def run_entities(self, entities):
        for entity in entities or []:
            if entity is None:
                continue
            self.run_entities(entity.visit(self.context))

    def running(self):
        with self.lock:
            return [(label, p) for label, p in self.processes if p.poll() is None]

    def shutdown(self, why):
        """launch's shutdown: SIGINT to every process, SIGTERM after 5 s, SIGKILL after 5 s more."""
        self.stopping.set()
        self.log('WARNING', 'launch', why)
        for signum, wait in ((signal.SIGINT, SIGTERM_TIMEOUT), (signal.SIGTERM, SIGKILL_TIMEOUT),
                             (signal.SIGKILL, None)):
            for label, process in self.running():
                if signum == signal.SIGTERM and Path(process.args[0]).parent.name == 'snakeboard_gaits':
                    # Not launch's: the emulator asks the package's stuck program for its stacks
                    # (snakeboard_gaits.console prints them on SIGUSR1; to others it would be fatal),
                    # so that a failed test says where it hung.
                    process.send_signal(signal.SIGUSR1)
                    time.sleep(0.2)
                if signum != signal.SIGINT:
                    self.log('ERROR', label, f'process[{label}] failed to terminate {wait} seconds after '
                                             f'receiving {signal.Signals(signum).name}, escalating')
                process.send_signal(signum)
            deadline = time.monotonic() + (wait or 5.0)
            while self.running() and time.monotonic() < deadline:
                time.sleep(0.01)
            if not self.running():
                break
        time.sleep(0.1)     # let the watchers print the exits


def parse_arguments(words):
    arguments = {}
    for word in words:
        match = re.fullmatch(r'([A-Za-z_][\w]*):=(.*)', word)
        if not match:
            raise SystemExit(f"launch_emulator: malformed launch argument '{word}', expected format '<name>:=<value>'")
        arguments[match.group(1)] = match.group(2)
    return arguments


def main(argv):
    package, file_name, *words = argv
    install_fake_modules()
    from ament_index_python.packages import get_package_share_directory
    path = Path(get_package_share_directory(package)) / 'launch' / file_name
    launcher = Launcher()
    requested = []

    def on_signal(signum, frame):
        requested.append(signum)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    launcher.context = Context(launcher, parse_arguments(words))
    with launcher.lock:
        launcher.run_entities([load_description(path)])
    while not requested and launcher.running():
        time.sleep(0.02)
    if requested:
        launcher.shutdown('user interrupted with ctrl-c (SIGINT)' if requested[0] == signal.SIGINT
                          else 'sigterm received, shutting down')
    for name in launcher.context.temporary_files:
        os.unlink(name)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
