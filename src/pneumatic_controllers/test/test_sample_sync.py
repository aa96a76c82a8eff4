"""SampleSync: one answer per sample, never a mix of two stamps, repeats, timeouts."""
from pneumatic_controllers.sample_sync import SampleSync

MS = 1_000_000


def everything(stamp):
    return True


def offer_all(sync, stamp, y, now=0.0, order=('state', 'pressure_1', 'pressure_2')):
    values = {'state': (y, 0.0), 'pressure_1': 3e5 + y, 'pressure_2': 2e5 + y}
    return [sync.offer(stamp, part, values[part], now) for part in order]


def test_parts_of_interleaved_samples_are_never_mixed():
    sync = SampleSync(sync_timeout=0.002, restart_gap=0.05)
    sync.offer(1 * MS, 'pressure_2', 2e5 + 1, 0.0)
    sync.offer(2 * MS, 'state', (2.0, 0.0), 0.0)
    sync.offer(1 * MS, 'state', (1.0, 0.0), 0.0)
    assert sync.take_ready(everything) == []        # neither sample is complete
    sync.offer(2 * MS, 'pressure_1', 3e5 + 2, 0.0)
    sync.offer(1 * MS, 'pressure_1', 3e5 + 1, 0.0)
    ready = sync.take_ready(everything)
    assert ready == [(1 * MS, {'state': (1.0, 0.0), 'pressure_1': 3e5 + 1, 'pressure_2': 2e5 + 1})]
    sync.answered(1 * MS, 0.5)
    sync.offer(2 * MS, 'pressure_2', 2e5 + 2, 0.0)
    assert sync.take_ready(everything) == [
        (2 * MS, {'state': (2.0, 0.0), 'pressure_1': 3e5 + 2, 'pressure_2': 2e5 + 2})]


def test_a_sample_waits_for_the_reference():
    sync = SampleSync(0.002, 0.05)
    sync.offer(5 * MS, 'state', (0.1, 0.0), 0.0)
    assert not sync.has_complete()                  # incomplete: waits for its parts
    offer_all(sync, 5 * MS, 0.1)
    assert sync.has_complete()                      # complete: waits for the reference
    assert sync.take_ready(lambda stamp: stamp < 5 * MS) == []
    assert sync.waiting() == [5 * MS]
    assert [s for s, _ in sync.take_ready(everything)] == [5 * MS]
    assert not sync.has_complete()


def test_a_repeated_sample_returns_the_cached_command_once_per_state_part():
    sync = SampleSync(0.002, 0.05)
    offer_all(sync, 0, 0.25)
    sync.take_ready(everything)
    sync.answered(0, 1.25)
    events = offer_all(sync, 0, 0.25, order=('pressure_1', 'state', 'pressure_2'))
    assert events == [(None, None), ('repeat', 1.25), (None, None)]
    assert sync.take_ready(everything) == []        # not handed out again
    assert sync.counters.repeats == 1


def test_an_incomplete_sample_times_out_only_when_a_newer_one_arrives():
    sync = SampleSync(sync_timeout=0.002, restart_gap=0.05)
    sync.offer(1 * MS, 'state', (1.0, 0.0), now=0.0)
    sync.offer(1 * MS, 'pressure_1', 3e5, now=0.0)
    assert sync.expire(now=1.0) == 0                # lockstep: nothing newer, keep waiting
    sync.offer(2 * MS, 'state', (2.0, 0.0), now=1.0)
    assert sync.expire(now=1.001) == 1              # realtime: the plant moved on
    assert sync.waiting() == [2 * MS]
    assert sync.counters.sync_timeouts == 1


def test_answering_a_newer_sample_supersedes_older_waiting_ones():
    sync = SampleSync(0.002, 0.05)
    sync.offer(1 * MS, 'state', (1.0, 0.0), 0.0)     # never completes
    offer_all(sync, 2 * MS, 2.0)
    assert [s for s, _ in sync.take_ready(everything)] == [2 * MS]
    sync.answered(2 * MS, 0.0)
    assert sync.waiting() == [] and sync.counters.superseded == 1
    sync.offer(1 * MS, 'pressure_1', 3e5, 0.0)               # a straggler of the dropped sample
    assert sync.counters.late == 1 and sync.waiting() == []


def test_stamps_jumping_back_mean_a_restart():
    sync = SampleSync(0.002, restart_gap=0.05)
    offer_all(sync, 900 * MS, 1.0)
    sync.take_ready(everything)
    sync.answered(900 * MS, 2.0)
    assert offer_all(sync, 0, 0.25)[0] == ('restart', None)
    assert sync.last_answered is None
    assert [s for s, _ in sync.take_ready(everything)] == [0]
    assert sync.counters.restarts == 1


def test_the_number_of_waiting_samples_is_bounded():
    sync = SampleSync(0.002, 0.05, max_waiting=3)
    for k in range(5):
        offer_all(sync, k * MS, float(k))
    assert sync.waiting() == [2 * MS, 3 * MS, 4 * MS]
    assert sync.counters.overflow == 2


def test_a_backlog_does_not_make_each_part_dearer():
    """Behind by 99 incomplete samples, a part still costs O(1): the reference is asked
    about complete samples only, and expiry stops at the first sample within its time."""
    sync = SampleSync(0.002, 0.05, max_waiting=100)
    for k in range(99):
        sync.offer(k * MS, 'state', (0.0, 0.0), now=0.0)
    asked = []

    def covered(stamp):
        asked.append(stamp)
        return True

    offer_all(sync, 99 * MS, 1.0, now=0.001)
    assert sync.expire(now=0.001) == 0            # the oldest is within its 2 ms
    assert [s for s, _ in sync.take_ready(covered)] == [99 * MS]
    assert asked == [99 * MS]
    assert sync.waiting() == [] and sync.counters.superseded == 99


def test_expiry_goes_oldest_first_and_keeps_complete_samples():
    sync = SampleSync(0.002, 0.05)
    sync.offer(0, 'state', (0.0, 0.0), now=0.0)
    offer_all(sync, MS, 1.0, now=0.0)              # complete, the reference not yet there
    sync.offer(2 * MS, 'pressure_1', 3e5, now=0.0)
    sync.offer(3 * MS, 'pressure_1', 3e5, now=0.01)
    assert sync.expire(now=0.01) == 1               # sample 0; stops at complete sample 1
    assert sync.waiting() == [MS, 2 * MS, 3 * MS]


def test_is_complete_tells_when_the_last_part_came_in():
    sync = SampleSync(0.002, 0.05)
    sync.offer(MS, 'pressure_2', 2e5, now=0.0)
    sync.offer(MS, 'state', (0.1, 0.0), now=0.0)
    assert not sync.is_complete(MS)
    sync.offer(MS, 'pressure_1', 3e5, now=0.0)
    assert sync.is_complete(MS)
    sync.take_ready(everything)
    assert not sync.is_complete(MS)              # answered: no longer waiting
