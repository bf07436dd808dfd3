"""The bus underneath the bridge: a reopenable port, frame bit lengths, bus load, error frames,
and a client that records every frame (tests, benchmarks)."""
import collections
import math
import threading
import time

import can

# socketcan error class bits (linux/can/error.h), carried in an error frame's arbitration id.
ERROR_CLASSES = {
    0x001: 'TX timeout', 0x002: 'lost arbitration', 0x004: 'controller problem',
    0x008: 'protocol violation', 0x010: 'transceiver status', 0x020: 'no ACK on transmission',
    0x040: 'bus-off', 0x080: 'bus error', 0x100: 'controller restarted',
}


# Error classes that report a state, not a failure: lost arbitration, a completed restart, and a
# controller problem whose only bit is "back to error active" (data[1] == 0x40).
_INFORMATIVE = 0x002 | 0x100
_CONTROLLER_PROBLEM, _BACK_TO_ERROR_ACTIVE = 0x004, 0x40


def is_fault(msg):
    """Whether an error frame reports a failure the bridge must stop for (bus-off, no ACK, TX
    timeout, bus or protocol errors, overflow or error-passive controller states)."""
    classes = msg.arbitration_id & ~_INFORMATIVE
    if classes == _CONTROLLER_PROBLEM and len(msg.data) > 1 and msg.data[1] == _BACK_TO_ERROR_ACTIVE:
        return False
    return bool(classes)


def describe_error_frame(msg):
    """Human-readable error classes of an error frame."""
    names = [name for bit, name in ERROR_CLASSES.items() if msg.arbitration_id & bit]
    return ', '.join(names) or f'error frame 0x{msg.arbitration_id:X}'


def frame_bits(msg):
    """Bits a classic CAN data frame occupies on the wire, worst-case bit stuffing included.

    Standard id: 47 fixed bits + 8 per data byte, extended id: 67 + 8 n; stuffing can add one bit
    per 4 of the 34 (54) + 8 n stuffed bits (SOF to CRC).
    """
    n = len(msg.data)
    fixed, stuffed = (67, 54) if msg.is_extended_id else (47, 34)
    return fixed + 8 * n + (stuffed + 8 * n - 1) // 4


class BusLoad:
    """Frames and bits over a sliding window, from both directions of one bus."""

    def __init__(self, window=1.0):
        self.window = window
        self._events = collections.deque()
        self._bits = 0

    def _expire(self, now):
        while self._events and self._events[0][0] < now - self.window:
            self._bits -= self._events.popleft()[1]

    def add(self, now, msg):
        """Count one frame seen at ``now`` [s]."""
        bits = frame_bits(msg)
        self._events.append((now, bits))
        self._bits += bits
        self._expire(now)

    def rates(self, now, bitrate):
        """(frames/s, % of ``bitrate``) over the window ending at ``now``."""
        self._expire(now)
        frames = len(self._events) / self.window
        percent = 100.0 * self._bits / self.window / bitrate if bitrate else math.nan
        return frames, percent


class BusPort:
    """A python-can bus that can be closed and reopened behind a stable ``send`` / ``recv``.

    Parameters
    ----------
    bus_options : dict
        ``can.Bus`` keyword arguments (``interface``, ``channel``, ``bitrate``, ...).
    bus_factory : callable
        ``can.Bus`` by default; tests inject a factory that fails or wraps.
    """

    def __init__(self, bus_options, bus_factory=can.Bus):
        self.options = dict(bus_options)
        self.factory = bus_factory
        self.bus = None
        # The loop thread and a configuring thread both send (and the loop may reopen meanwhile); not
        # every backend (python-can-remote's websocket) tolerates interleaved writes.
        self._lock = threading.RLock()

    @property
    def is_open(self):
        return self.bus is not None

    def open(self):
        """Open the bus (closing a previous one first)."""
        with self._lock:
            self.close()
            self.bus = self.factory(**self.options)

    def close(self):
        """Close the bus if open; errors on close are ignored (it is going away)."""
        with self._lock:
            bus, self.bus = self.bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except (can.CanError, OSError):
                pass

    def send(self, msg, timeout=None):
        """Send ``msg``; raises can.CanOperationError when the bus is closed."""
        with self._lock:
            if self.bus is None:
                raise can.CanOperationError('bus is closed')
            self.bus.send(msg, timeout=timeout)

    def recv(self, timeout):
        """Receive one frame or None within ``timeout``; raises can.CanOperationError when closed."""
        bus = self.bus   # not under the lock: a receive waits, and a reopen must not wait for it
        if bus is None:
            raise can.CanOperationError('bus is closed')
        return bus.recv(timeout)


class FrameRecorder:
    """A client on ``bus`` that records every frame with its receive time (monotonic), in a thread.

    ``frames`` is a list of (time, can.Message), appended while it runs; :meth:`close` stops the
    thread and shuts the bus down.
    """

    def __init__(self, bus):
        self.bus = bus
        self.frames = []
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read, name='frame-recorder', daemon=True)
        self._reader.start()

    def _read(self):
        while not self._stop.is_set():
            msg = self.bus.recv(0.05)
            if msg is not None:
                self.frames.append((time.monotonic(), msg))

    def since(self, t0):
        """The frames received at or after ``t0``."""
        return [m for t, m in list(self.frames) if t >= t0]

    def first(self, t0, wanted):
        """Receive time of the first frame since ``t0`` for which ``wanted(msg)`` holds, else None."""
        return next((t for t, m in list(self.frames) if t >= t0 and wanted(m)), None)

    def close(self):
        """Stop recording and shut the bus down."""
        self._stop.set()
        self._reader.join()
        self.bus.shutdown()
