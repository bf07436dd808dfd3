"""CANopen (CiA 301) and CiA 402 drive profile codec, and the bridge side of a CiA 402 drive.

Object layout and COB-IDs follow CiA 301 (predefined connection set) and CiA 402 (drive profile):
NMT 0x000, SYNC 0x080, EMCY 0x080 + node, TPDO1..2 0x180/0x280 + node, RPDO1..2 0x200/0x300 + node,
SDO 0x600/0x580 + node, heartbeat 0x700 + node. The drive runs in cyclic synchronous position mode
(6060h = 8): every SYNC it latches the RPDOs received since the previous SYNC and answers with its
TPDOs. Configuration at start-up goes over SDO with the `canopen` library's client.
"""
import enum
import functools
import struct
from dataclasses import dataclass
from importlib import resources

import can
import canopen

from snakeboard_gaits.drives.interface import Drive, DriveNotAnswering, DriveStatus, Feedback, Goal, Protocol

NMT_ID = 0x000
SYNC_ID = 0x080
EMCY_BASE = 0x080
TPDO_BASE = (0x180, 0x280)
RPDO_BASE = (0x200, 0x300)
SDO_TX_BASE = 0x580
SDO_RX_BASE = 0x600
HEARTBEAT_BASE = 0x700


class NmtCommand(enum.IntEnum):
    """NMT command specifiers (CiA 301 7.2.8.3.1)."""

    START = 0x01
    STOP = 0x02
    PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


class NmtState(enum.IntEnum):
    """NMT states as carried by a heartbeat (CiA 301 7.2.8.3.2.1)."""

    BOOT_UP = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


class Controlword(enum.IntEnum):
    """CiA 402 device control commands (controlword 6040h values)."""

    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007
    ENABLE_OPERATION = 0x000F
    FAULT_RESET = 0x0080


class State402(enum.Enum):
    """CiA 402 power drive system states, decoded from the statusword 6041h."""

    NOT_READY_TO_SWITCH_ON = 'not ready to switch on'
    SWITCH_ON_DISABLED = 'switch on disabled'
    READY_TO_SWITCH_ON = 'ready to switch on'
    SWITCHED_ON = 'switched on'
    OPERATION_ENABLED = 'operation enabled'
    QUICK_STOP_ACTIVE = 'quick stop active'
    FAULT_REACTION_ACTIVE = 'fault reaction active'
    FAULT = 'fault'


# (mask, value, state), checked in order; CiA 402 table 30.
_STATUSWORD_PATTERNS = (
    (0x004F, 0x0000, State402.NOT_READY_TO_SWITCH_ON),
    (0x004F, 0x0040, State402.SWITCH_ON_DISABLED),
    (0x006F, 0x0021, State402.READY_TO_SWITCH_ON),
    (0x006F, 0x0023, State402.SWITCHED_ON),
    (0x006F, 0x0027, State402.OPERATION_ENABLED),
    (0x006F, 0x0007, State402.QUICK_STOP_ACTIVE),
    (0x004F, 0x000F, State402.FAULT_REACTION_ACTIVE),
    (0x004F, 0x0008, State402.FAULT),
)

# The canonical statusword a drive reports in each state (bits 0-6; used by the simulated drive).
STATUSWORD_OF_STATE = {
    State402.NOT_READY_TO_SWITCH_ON: 0x0000,
    State402.SWITCH_ON_DISABLED: 0x0040,
    State402.READY_TO_SWITCH_ON: 0x0021,
    State402.SWITCHED_ON: 0x0023,
    State402.OPERATION_ENABLED: 0x0027,
    State402.QUICK_STOP_ACTIVE: 0x0007,
    State402.FAULT_REACTION_ACTIVE: 0x000F,
    State402.FAULT: 0x0008,
}

# The states in which the power stage may drive the motor (CiA 402: high-level power enabled).
POWERED_STATES = (State402.OPERATION_ENABLED, State402.QUICK_STOP_ACTIVE, State402.FAULT_REACTION_ACTIVE)

MODE_CYCLIC_SYNC_POSITION = 8

# Objects of the drive profile used here (index, subindex, bits).
CONTROLWORD = (0x6040, 0, 16)
STATUSWORD = (0x6041, 0, 16)
MODES_OF_OPERATION = (0x6060, 0, 8)
POSITION_ACTUAL = (0x6064, 0, 32)
VELOCITY_ACTUAL = (0x606C, 0, 32)
CURRENT_ACTUAL = (0x6078, 0, 16)      # per mille of the motor rated current 6075h
MOTOR_RATED_CURRENT = (0x6075, 0, 32)  # mA
TARGET_POSITION = (0x607A, 0, 32)
VELOCITY_OFFSET = (0x60B1, 0, 32)
CONSUMER_HEARTBEAT_TIME = (0x1016, 1, 32)
PRODUCER_HEARTBEAT_TIME = (0x1017, 0, 16)
COMMUNICATION_CYCLE_PERIOD = (0x1006, 0, 32)  # us
DEVICE_TYPE = (0x1000, 0, 32)

# The PDO mapping the bridge writes at start-up: two RPDOs (8-byte limit) and two TPDOs, the first
# TPDO starting with the statusword as the drives ship it.
RPDO_MAPPING = ((CONTROLWORD, TARGET_POSITION), (VELOCITY_OFFSET,))
TPDO_MAPPING = ((STATUSWORD, POSITION_ACTUAL), (VELOCITY_ACTUAL, CURRENT_ACTUAL))
SYNCHRONOUS_EVERY_SYNC = 1
SIGNED_OBJECTS = {0x6064, 0x606C, 0x6078, 0x607A, 0x60B1}

EMCY_HEARTBEAT_ERROR = 0x8130
# CiA 301 communication errors a drive answers with its 1029h:1 behaviour (heartbeat or life guard
# lost, bus off left): it may have left NMT operational, and with it its PDOs.
COMMUNICATION_ERRORS = (EMCY_HEARTBEAT_ERROR, 0x8140)
EMCY_NAMES = {
    0x0000: 'error reset or no error',
    0x1000: 'generic error',
    0x2310: 'continuous over-current',
    0x3210: 'DC link over-voltage',
    0x3220: 'DC link under-voltage',
    0x4210: 'excess temperature device',
    0x5530: 'EEPROM error',
    0x8110: 'CAN overrun',
    0x8120: 'CAN in error passive mode',
    0x8130: 'life guard or heartbeat error',
    0x8140: 'recovered from bus off',
    0x8611: 'following error',
}


def eds_path():
    """Return the path of the packaged EDS of the simulated (and minimal real) CiA 402 drive."""
    return str(resources.files('snakeboard_gaits.drives').joinpath('data/cia402_drive.eds'))


def sent_by_master(cob_id, master_id):
    """Whether a COB-ID is one the master (the bridge) sends: NMT, SYNC, RPDO, SDO request, its heartbeat."""
    return (cob_id in (NMT_ID, SYNC_ID, HEARTBEAT_BASE + master_id)
            or any(base < cob_id <= base + 0x7F for base in (*RPDO_BASE, SDO_RX_BASE)))


def nmt_frame(command, node_id=0):
    """NMT module control frame; ``node_id`` 0 addresses every node."""
    return can.Message(arbitration_id=NMT_ID, data=bytes([int(command), node_id]), is_extended_id=False)


def sync_frame():
    """SYNC frame without the optional counter."""
    return can.Message(arbitration_id=SYNC_ID, data=b'', is_extended_id=False)


def heartbeat_frame(node_id, state):
    """Heartbeat (error control) frame of ``node_id`` in NMT ``state``."""
    return can.Message(arbitration_id=HEARTBEAT_BASE + node_id, data=bytes([int(state)]),
                       is_extended_id=False)


def decode_heartbeat(data):
    """Return the :class:`NmtState` carried by a heartbeat frame's data."""
    return NmtState(data[0] & 0x7F)


def consumer_heartbeat_entry(producer_id, time_ms):
    """Value of a 1016h sub-entry: producer node id in bits 16-23, consumer time [ms] in bits 0-15."""
    if not (1 <= producer_id <= 127 and 0 < time_ms <= 0xFFFF):
        raise ValueError(f'heartbeat consumer needs node id 1..127 and 1..65535 ms, got '
                         f'{producer_id}, {time_ms}')
    return (producer_id << 16) | time_ms


@dataclass(frozen=True)
class Emcy:
    """A decoded emergency message: error code 603Fh-style, error register 1001h, vendor bytes."""

    code: int
    register: int
    vendor: bytes

    @property
    def description(self):
        name = EMCY_NAMES.get(self.code, EMCY_NAMES.get(self.code & 0xFF00, 'unknown'))
        return f'EMCY 0x{self.code:04X} ({name}), error register 0x{self.register:02X}'


def emcy_frame(node_id, code, register, vendor=b'\0' * 5):
    """EMCY frame: error code (u16 LE), error register (u8), 5 manufacturer-specific bytes."""
    data = struct.pack('<HB', code, register) + bytes(vendor).ljust(5, b'\0')[:5]
    return can.Message(arbitration_id=EMCY_BASE + node_id, data=data, is_extended_id=False)


def decode_emcy(data):
    """Decode an EMCY frame's 8 data bytes into an :class:`Emcy`."""
    code, register = struct.unpack_from('<HB', bytes(data).ljust(8, b'\0'))
    return Emcy(code, register, bytes(data[3:8]))


def mapping_entry(obj):
    """PDO mapping entry (1600h/1A00h sub n): index << 16 | subindex << 8 | length in bits."""
    index, subindex, bits = obj
    return (index << 16) | (subindex << 8) | bits


def decode_mapping_entry(entry):
    """Inverse of :func:`mapping_entry`: (index, subindex, bits)."""
    return entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF


def _fmt(obj):
    index, _, bits = obj
    code = {8: 'b', 16: 'h', 32: 'i'}[bits]
    return code if index in SIGNED_OBJECTS else code.upper()


@functools.lru_cache(maxsize=None)
def _layout(mapping):
    """The compiled little-endian layout of a (tuple) mapping; PDOs are packed every control tick."""
    return struct.Struct('<' + ''.join(_fmt(obj) for obj in mapping))


def pack_pdo(mapping, values):
    """Pack ``values`` (one per mapped object, in order) little-endian as the mapping lays them out."""
    return _layout(tuple(mapping)).pack(*(int(v) for v in values))


def unpack_pdo(mapping, data):
    """Unpack PDO data into a tuple of integers, one per mapped object."""
    layout = _layout(tuple(mapping))
    if len(data) < layout.size:
        raise ValueError(f'PDO of {len(data)} bytes is shorter than its mapping ({layout.size})')
    return layout.unpack_from(bytes(data))


@functools.lru_cache(maxsize=1024)
def decode_statusword(statusword):
    """Return the :class:`State402` of a statusword."""
    for mask, value, state in _STATUSWORD_PATTERNS:
        if statusword & mask == value:
            return state
    raise ValueError(f'statusword 0x{statusword:04X} matches no CiA 402 state')


def next_controlword(state, goal, previous):
    """Controlword that moves a drive in ``state`` one transition towards ``goal``.

    Parameters
    ----------
    state : State402
        The state decoded from the drive's last statusword.
    goal : Goal
        ``ENABLE`` (operation enabled), ``DISABLE`` (ready to switch on: power stage off),
        ``QUICK_STOP`` or ``FAULT_RESET``.
    previous : int
        The controlword sent last; a fault reset needs a rising edge of bit 7.

    Returns
    -------
    int
    """
    if goal is Goal.QUICK_STOP:
        if state in (State402.OPERATION_ENABLED, State402.QUICK_STOP_ACTIVE):
            return Controlword.QUICK_STOP
        return Controlword.DISABLE_VOLTAGE if state is not State402.READY_TO_SWITCH_ON \
            else Controlword.SHUTDOWN
    if state in (State402.FAULT, State402.FAULT_REACTION_ACTIVE):
        if goal in (Goal.ENABLE, Goal.FAULT_RESET) and state is State402.FAULT:
            return Controlword.DISABLE_VOLTAGE if previous & 0x80 else Controlword.FAULT_RESET
        return Controlword.DISABLE_VOLTAGE
    if goal is Goal.ENABLE:
        return {State402.SWITCH_ON_DISABLED: Controlword.SHUTDOWN,
                State402.READY_TO_SWITCH_ON: Controlword.SWITCH_ON,
                State402.SWITCHED_ON: Controlword.ENABLE_OPERATION,
                State402.OPERATION_ENABLED: Controlword.ENABLE_OPERATION,
                State402.QUICK_STOP_ACTIVE: Controlword.DISABLE_VOLTAGE,
                }.get(state, Controlword.DISABLE_VOLTAGE)
    return Controlword.SHUTDOWN if state is not State402.NOT_READY_TO_SWITCH_ON \
        else Controlword.DISABLE_VOLTAGE


def pdo_configuration(node_id, mappings, bases, transmission_type):
    """SDO writes (index, subindex, value, bits) that install ``mappings`` as PDOs 1..n.

    The CiA 301 sequence: invalidate the COB-ID (bit 31), clear the mapping count, write the
    entries, set the count, set the transmission type, then write the valid COB-ID.
    """
    is_rpdo = bases is RPDO_BASE
    comm, mapp = (0x1400, 0x1600) if is_rpdo else (0x1800, 0x1A00)
    writes = []
    for n, objects in enumerate(mappings):
        cob_id = bases[n] + node_id
        writes.append((comm + n, 1, cob_id | 0x8000_0000, 32))
        writes.append((mapp + n, 0, 0, 8))
        writes.extend((mapp + n, k + 1, mapping_entry(obj), 32) for k, obj in enumerate(objects))
        writes.append((mapp + n, 0, len(objects), 8))
        writes.append((comm + n, 2, transmission_type, 8))
        writes.append((comm + n, 1, cob_id, 32))
    return writes


def startup_configuration(node_id, master_id, consumer_time_ms, producer_time_ms, cycle_period_s):
    """Every SDO write (index, subindex, value, bits) of the bridge's start-up configuration."""
    return ([(*MODES_OF_OPERATION[:2], MODE_CYCLIC_SYNC_POSITION, 8),
             (*COMMUNICATION_CYCLE_PERIOD[:2], int(round(cycle_period_s * 1e6)), 32),
             (*CONSUMER_HEARTBEAT_TIME[:2], consumer_heartbeat_entry(master_id, consumer_time_ms), 32),
             (*PRODUCER_HEARTBEAT_TIME[:2], producer_time_ms, 16)]
            + pdo_configuration(node_id, RPDO_MAPPING, RPDO_BASE, SYNCHRONOUS_EVERY_SYNC)
            + pdo_configuration(node_id, TPDO_MAPPING, TPDO_BASE, SYNCHRONOUS_EVERY_SYNC))


class Cia402Drive(Drive):
    """Bridge side of one CiA 402 drive in cyclic synchronous position mode.

    Parameters
    ----------
    joint : str
        Joint the drive moves.
    node_id : int
        CANopen node id (1..127).
    network : canopen.Network
        The bridge's network; its bus is the bridge's bus and it is fed every received frame.
    settings : dict
        ``master_id``, ``heartbeat_consumer_ms``, ``heartbeat_producer_ms``, ``control_period``,
        ``sdo_timeout``, ``rated_current`` [A].
    """

    def __init__(self, joint, node_id, network, settings):
        super().__init__(joint, node_id)
        self.settings = settings
        self.sdo_node = canopen.RemoteNode(node_id, eds_path())
        self.sdo_node.sdo.RESPONSE_TIMEOUT = settings['sdo_timeout']
        network.add_node(self.sdo_node)
        self.statusword = None
        self.controlword = Controlword.DISABLE_VOLTAGE
        self._velocity = None
        self._current = 0.0
        self._not_operational = 0       # heartbeats in a row reporting an NMT state other than operational

    def configure(self):
        # Pre-operational first: a drive left in NMT stopped (by its 1029h error behaviour, another
        # master) serves no SDO until it is told to leave that state.
        self.sdo_node.nmt.send_command(NmtCommand.PRE_OPERATIONAL)
        try:
            self.sdo_node.sdo.upload(*DEVICE_TYPE[:2])
        except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
            raise DriveNotAnswering(f'{self.joint} (CiA 402 node {self.node_id}) does not answer SDO: '
                                    f'{exc}') from exc
        s = self.settings
        for index, subindex, value, bits in startup_configuration(
                self.node_id, s['master_id'], s['heartbeat_consumer_ms'], s['heartbeat_producer_ms'],
                s['control_period']):
            try:
                self.sdo_node.sdo.download(index, subindex, value.to_bytes(bits // 8, 'little'))
            except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
                raise DriveNotAnswering(f'{self.joint} (node {self.node_id}): SDO write '
                                        f'{index:04X}h:{subindex} failed: {exc}') from exc
        self.sdo_node.nmt.send_command(NmtCommand.START)

    def handle(self, msg, now):
        cob = msg.arbitration_id
        if cob == TPDO_BASE[0] + self.node_id:
            self.statusword, position = unpack_pdo(TPDO_MAPPING[0], msg.data)
            self.confirmed = True
            velocity = self._velocity if self._velocity is not None else 0.0
            self.feedback = Feedback(float(position), velocity, self._current, now)
        elif cob == TPDO_BASE[1] + self.node_id:
            velocity, per_mille = unpack_pdo(TPDO_MAPPING[1], msg.data)
            self._velocity = float(velocity)
            self._current = per_mille * 1e-3 * self.settings['rated_current']
            if self.feedback is not None:
                self.feedback = Feedback(self.feedback.position, self._velocity, self._current,
                                         self.feedback.stamp)
        elif cob == EMCY_BASE + self.node_id:
            emcy = decode_emcy(msg.data)
            if emcy.code != 0:
                self.latch_fault(emcy.description, emcy.code)
            if emcy.code in COMMUNICATION_ERRORS:
                # Its 1029h reaction (default: to pre-operational) follows at once, but the heartbeat
                # that shows it may come after an operator's recover: configure it again regardless.
                self.needs_configuration = True
        elif cob == HEARTBEAT_BASE + self.node_id:
            self.heartbeat_stamp = now
            nmt = decode_heartbeat(msg.data) if msg.data else None
            # Two heartbeats in a row outside operational, or a boot-up: the first one after NMT
            # start may have been sent just before the drive took the command.
            self._not_operational = 0 if nmt is NmtState.OPERATIONAL else self._not_operational + 1
            if not self.needs_configuration and (nmt is NmtState.BOOT_UP or self._not_operational >= 2):
                # A restart (its configuration is lost) or a drop to pre-operational / stopped (its
                # 1029h reaction to a communication error): no PDOs any more until configured again.
                self.needs_configuration = True
                what = 'restarted (boot-up message)' if nmt is NmtState.BOOT_UP else f'left NMT operational: {nmt}'
                self.latch_fault(f'NMT: {what}', 0)
        else:
            return False
        self.seen = True
        return True

    @property
    def state(self):
        return None if self.statusword is None else decode_statusword(self.statusword)

    def status(self):
        state = self.state
        name = 'no feedback' if state is None else state.value
        fault = state in (State402.FAULT, State402.FAULT_REACTION_ACTIVE) or self.fault_text is not None
        text = self.fault_text or ('fault (statusword)' if fault else '')
        return DriveStatus(name, state is State402.OPERATION_ENABLED, fault, self.error_code, text,
                           state is None or state in POWERED_STATES)

    def frames(self, command):
        state = self.state
        if state is None:
            self.controlword = Controlword.DISABLE_VOLTAGE
        else:
            self.controlword = next_controlword(state, command.goal, self.controlword)
        rpdo1 = pack_pdo(RPDO_MAPPING[0], (self.controlword, round(command.position)))
        rpdo2 = pack_pdo(RPDO_MAPPING[1], (round(command.velocity),))
        return [can.Message(arbitration_id=RPDO_BASE[0] + self.node_id, data=rpdo1, is_extended_id=False),
                can.Message(arbitration_id=RPDO_BASE[1] + self.node_id, data=rpdo2, is_extended_id=False)]



class Cia402Protocol(Protocol):
    """The bus-wide part of CiA 402 operation: SYNC every control period and the bridge heartbeat.

    Parameters
    ----------
    bus : can.BusABC
        The bridge's bus.
    settings : dict
        See :class:`Cia402Drive`; ``master_id`` is the bridge's own node id (heartbeat producer).
    """

    name = 'cia402'
    enable_takes_target = True

    def __init__(self, bus, settings):
        self.settings = settings
        self.network = canopen.Network(bus)

    def make_drive(self, joint, node_id):
        return Cia402Drive(joint, node_id, self.network, self.settings)

    def on_frame(self, msg):
        if not (msg.is_error_frame or msg.is_remote_frame):
            self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)

    def cycle_frames(self):
        return [sync_frame()]

    def heartbeat_frames(self):
        return [heartbeat_frame(self.settings['master_id'], NmtState.OPERATIONAL)]

    def shutdown_frames(self):
        return [nmt_frame(NmtCommand.PRE_OPERATIONAL)]

    def release(self, drives):
        # CiA 301: a consumer heartbeat time of 0 disables that entry of 1016h; the drive then takes
        # the end of this bridge's heartbeat for the normal stop it is (else EMCY 8130h, fault).
        problems = []
        for drive in drives:
            try:
                drive.sdo_node.sdo.download(*CONSUMER_HEARTBEAT_TIME[:2], (0).to_bytes(4, 'little'))
            except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
                problems.append(f'{drive.joint} (node {drive.node_id}) still consumes the bridge heartbeat '
                                f'(1016h:1 not cleared: {exc}); it will report a heartbeat error')
        return problems
