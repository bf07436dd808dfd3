"""Stop requests (SIGINT, SIGTERM) for the package's processes, the way ROS 2 launch delivers them.

Ctrl-C on ``ros2 launch`` reaches every process of the terminal's group, then launch sends each its
own SIGINT, and SIGTERM 5 s later: a node gets SIGINT twice, the second often while it disables the
drives. Python's default turns each into a KeyboardInterrupt wherever the main thread is, so the
second one broke the cleanup (tracebacks, exit -2, "process has died"). Here a signal is a request:

- a **node** (and every long-running tool: motor_sim, the recorder, run_experiment) records it; rclpy,
  initialised after :func:`install`, chains its own handler to this one, so the first signal ends the
  executor's spin and none raises anywhere; the cleanup runs to its end and the process exits 0;
  only its construction is :func:`abortable` (nothing to clean up yet): a request ends it at once;
- an **interruptible** tool (a computation: simulate_gait, identify_model, ...) gets one
  KeyboardInterrupt for the first signal, and later ones are only recorded.

No ROS import here: :mod:`snakeboard_gaits.console` installs this before importing anything heavy
(numba kernels, rclpy), so even a Ctrl-C during the seconds of start-up is a clean exit.
"""
import contextlib
import signal
import sys

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_received = []
_abortable = False      # inside abortable() until its one KeyboardInterrupt


def _record(signum, frame):
    global _abortable
    _received.append(signum)
    if _abortable:
        _abortable = False          # one interrupt: a second signal must not break the way out
        raise KeyboardInterrupt(signal.Signals(signum).name)


def _interrupt_once(signum, frame):
    _received.append(signum)
    if len(_received) == 1:
        raise KeyboardInterrupt(signal.Signals(signum).name)


def install(interruptible=False):
    """Handle SIGINT and SIGTERM from now on (call before ``rclpy.init``); idempotent.

    Parameters
    ----------
    interruptible : bool
        Raise KeyboardInterrupt for the first signal (a computation to abort) instead of only
        recording it (a process with a cleanup of its own).
    """
    handler = _interrupt_once if interruptible else _record
    for sig in SIGNALS:
        signal.signal(sig, handler)


@contextlib.contextmanager
def abortable():
    """A stretch (a node's start-up) that a stop request ends at once with KeyboardInterrupt.

    A node records signals and cleans up after its spin; but its start-up (a numba kernel compiled
    cold: 24 s, minutes under load) checks nothing, and launch kills it with -9 after 10 s. A request
    that came before the stretch ends it on entry.
    """
    global _abortable
    if _received:
        raise KeyboardInterrupt(describe())
    _abortable = True
    try:
        yield
    finally:
        _abortable = False


def end_abortable():
    """End the :func:`abortable` stretch early: what follows holds what only an orderly cleanup
    releases (enabled drives), so a stop request is only recorded from here."""
    global _abortable
    _abortable = False


def ignore_from_now_on():
    """Ignore SIGINT and SIGTERM (the process is exiting).

    Python's finalisation puts the default action back for signals it handles, so a late SIGINT
    (launch's own, after the terminal's) would end an exit that is already clean with status -2.
    """
    for sig in SIGNALS:
        signal.signal(sig, signal.SIG_IGN)


def requested():
    """Whether a stop was requested (a SIGINT or SIGTERM arrived since :func:`install`)."""
    return bool(_received)


def describe():
    """The signals received so far, e.g. ``'SIGINT, SIGTERM'`` (empty when none)."""
    return ', '.join(signal.Signals(s).name for s in _received)


def stopped(program):
    """Report a requested stop on stderr; returns the exit status of a clean stop (0)."""
    print(f'{program}: stopped on request ({describe() or "interrupted"})', file=sys.stderr, flush=True)
    return 0
