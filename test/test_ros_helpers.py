"""The test harness itself: its spin survives an entity destroyed under the executor's wait set (a
race of the test thread, not a failure of the node under test), and nothing else."""
import threading

from rclpy.exceptions import InvalidHandle
from rclpy.waitable import NumberOfEntities, Waitable

from ros_helpers import wait_until


class DestroyedOnce(Waitable):
    """Raises InvalidHandle while being added to a wait set, as an entity destroyed meanwhile does."""

    def __init__(self, callback_group, times=1):
        super().__init__(callback_group)
        self.times = times

    def add_to_wait_set(self, wait_set):
        if self.times:
            self.times -= 1
            raise InvalidHandle('cannot use Destroyable because destruction was requested')

    def is_ready(self, wait_set):
        return False

    def get_num_entities(self):
        return NumberOfEntities()

    def take_data(self):
        return None

    async def execute(self, taken_data):
        return None


def test_an_entity_destroyed_under_the_wait_set_does_not_end_the_spin(harness):
    harness.node.add_waitable(DestroyedOnce(harness.node.default_callback_group))
    ticks = []
    harness.node.create_timer(0.01, lambda: ticks.append(1))
    wait_until(lambda: len(ticks) >= 5, 10.0, what='timer ticks after the destroyed entity')


def test_an_invalid_handle_in_a_callback_still_fails(harness):
    died = threading.Event()
    threading.excepthook, previous = (lambda args: died.set()), threading.excepthook
    try:
        def callback():
            raise InvalidHandle('used after destruction')
        harness.node.create_timer(0.01, callback)
        wait_until(died.is_set, 10.0, what='the spin thread to end with the callback\'s error')
    finally:
        threading.excepthook = previous
