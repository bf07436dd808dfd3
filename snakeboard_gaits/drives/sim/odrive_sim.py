"""A simulated ODrive axis speaking CANSimple: axis state machine, cyclic messages, watchdog.

Every message addressed to the axis feeds its watchdog; in closed loop an expired watchdog sets
WATCHDOG_TIMER_EXPIRED and idles the axis. Entering closed loop takes the estimated position as the
input position (no jump). Estop sets ESTOP_REQUESTED; Clear_Errors clears every error.
"""
import struct

from snakeboard_gaits.drives import odrive
from snakeboard_gaits.drives.odrive import AxisState, Cmd


class SimODriveAxis:
    """One simulated ODrive axis.

    Parameters
    ----------
    joint : str
        Joint name (for messages).
    node_id : int
        CANSimple node id.
    motor : MotorModel
        The motor and belt it drives.
    emit : callable
        Sends a frame (through the fault injection of the owner).
    rates : dict
        ``heartbeat_msg_rate_ms``, ``encoder_msg_rate_ms``, ``iq_msg_rate_ms``, ``watchdog_timeout``
        [s], ``enable_watchdog``: the axis's stored configuration.
    endpoints : dict
        name -> endpoint id accepted by RxSdo writes (see ``odrive.ENDPOINT_TYPES``).
    """

    def __init__(self, joint, node_id, motor, emit, rates, endpoints):
        self.joint = joint
        self.node_id = node_id
        self.motor = motor
        self.emit = emit
        self.config = dict(rates)
        self.endpoint_names = {i: name for name, i in endpoints.items()}
        self.axis_state = AxisState.IDLE
        self.axis_error = 0
        self.control_mode = odrive.ControlMode.POSITION_CONTROL
        self.input_mode = odrive.InputMode.PASSTHROUGH
        self.input_pos = motor.position
        self.vel_ff = 0.0
        self.heartbeat_dropped = False
        self._last_feed = None
        self._due = {'heartbeat_msg_rate_ms': 0.0, 'encoder_msg_rate_ms': 0.0, 'iq_msg_rate_ms': 0.0}

    def on_frame(self, msg, now):
        """Handle a frame from the bus."""
        node, cmd = odrive.split_id(msg.arbitration_id)
        if node != self.node_id or msg.is_remote_frame:
            return
        self._last_feed = now
        data = bytes(msg.data)
        if cmd == Cmd.SET_AXIS_STATE:
            requested = AxisState(struct.unpack_from('<I', data)[0])
            if requested is AxisState.CLOSED_LOOP_CONTROL and not self.axis_error:
                if self.axis_state is not AxisState.CLOSED_LOOP_CONTROL:
                    self.input_pos, self.vel_ff = self.motor.position, 0.0
                self.axis_state = requested
            elif requested is AxisState.IDLE:
                self.axis_state = requested
        elif cmd == Cmd.SET_CONTROLLER_MODE:
            control, inputs = struct.unpack_from('<II', data)
            self.control_mode, self.input_mode = odrive.ControlMode(control), odrive.InputMode(inputs)
        elif cmd == Cmd.SET_INPUT_POS:
            self.input_pos, self.vel_ff, _ = odrive.decode_set_input_pos(data)
        elif cmd == Cmd.ESTOP:
            self.raise_error(odrive.ESTOP_REQUESTED)
        elif cmd == Cmd.CLEAR_ERRORS:
            self.axis_error = 0
        elif cmd == Cmd.RX_SDO:
            opcode, endpoint_id, raw = odrive.decode_rx_sdo(data)
            name = self.endpoint_names.get(endpoint_id)
            if opcode == 1 and name is not None:
                code = odrive.ENDPOINT_TYPES[name]
                self.config[name] = struct.unpack_from('<' + code, raw)[0]

    def raise_error(self, bits):
        """Set axis error bits and disarm (idle)."""
        self.axis_error |= bits
        self.axis_state = AxisState.IDLE

    def step(self, now, dt):
        """Advance the motor ``dt`` and run watchdog and cyclic messages at ``now``."""
        closed_loop = self.axis_state is AxisState.CLOSED_LOOP_CONTROL
        if closed_loop and self.config['enable_watchdog'] and self._last_feed is not None \
                and now - self._last_feed > self.config['watchdog_timeout']:
            self.raise_error(odrive.WATCHDOG_TIMER_EXPIRED)
            closed_loop = False
        if closed_loop:
            self.motor.step(dt, 'position', self.input_pos, self.vel_ff)
        else:
            self.motor.step(dt, 'off')
        m = self.motor
        quantized = m.encoder_counts() / m.params.counts_per_rev
        messages = {'heartbeat_msg_rate_ms': lambda: odrive.heartbeat(self.node_id, self.axis_error, self.axis_state),
                    'encoder_msg_rate_ms': lambda: odrive.encoder_estimates(self.node_id, quantized, m.velocity),
                    'iq_msg_rate_ms': lambda: odrive.iq(self.node_id, m.current, m.current)}
        for name, make in messages.items():
            rate = self.config[name] * 1e-3
            if rate and now >= self._due[name]:
                self._due[name] = max(self._due[name] + rate, now)
                if not (name == 'heartbeat_msg_rate_ms' and self.heartbeat_dropped):
                    self.emit(make())

    @property
    def stopped(self):
        """Whether the motor is not driven."""
        return self.axis_state is not AxisState.CLOSED_LOOP_CONTROL
