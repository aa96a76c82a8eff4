"""message_loss.SequenceGaps: messages lost counted from publication sequence numbers."""
from pneumatic_eval.message_loss import UNSUPPORTED, SequenceGaps


def observe_all(numbers, countable=True):
    gaps = SequenceGaps()
    for n in numbers:
        gaps.observe(n, countable)
    return gaps


def test_one_writer_without_loss_counts_none():
    gaps = observe_all(range(1, 1001))
    assert (gaps.lost, gaps.writers, gaps.uncounted) == (0, 1, 0)


def test_one_writer_counts_each_skipped_number():
    assert observe_all([1, 2, 5, 6, 10]).lost == 2 + 3


def test_a_reader_that_joins_a_running_writer_counts_nothing_before_its_first_message():
    assert observe_all([5000, 5001, 5002]).lost == 0


def test_a_restarted_writer_is_a_new_writer_not_a_gap():
    gaps = observe_all([7, 8, 9, 1, 2, 4])
    assert (gaps.lost, gaps.writers) == (1, 2)


def test_messages_taken_while_several_writers_are_matched_are_not_counted_but_said():
    gaps = observe_all([1, 100, 2, 101], countable=False)
    assert (gaps.lost, gaps.uncounted) == (0, 4)


def test_no_sequence_numbers_count_nothing():
    gaps = observe_all([None, None, UNSUPPORTED])
    assert (gaps.lost, gaps.uncounted) == (0, 3)


def test_after_an_overlap_of_two_writers_the_remaining_one_is_counted_afresh():
    gaps = SequenceGaps()
    for sequence, countable in ((5, True), (6, False), (5002, False), (5003, True),
                                (5004, True), (5006, True)):
        gaps.observe(sequence, countable)
    assert gaps.lost == 1                      # 5005, not the 4996 between 6 and 5003
