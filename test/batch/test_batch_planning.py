"""Batch planning: inputs to bags, output names, set ranges, digests, records."""

import shutil

from batch_stubs import write_long_bag
from dr_stereo_ros.batch.assemble import merge_reports
from dr_stereo_ros.batch.planning import (bag_digest, find_bags, is_bag, max_sets, plan_bags,
                                          split_sets)
from dr_stereo_ros.batch.records import check_complete, read_record, write_record
from dr_stereo_ros.replay.offline import SetRange
from dr_stereo_ros.replay.report import ReplayReport
import pytest


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    """Return a folder: day1/{a (mcap), b (sqlite3)}, day2/c/, loose.mcap, notes.txt."""
    root = tmp_path_factory.mktemp('fleet')
    write_long_bag(root / 'day1' / 'a', sets=4)
    write_long_bag(root / 'day1' / 'b', sets=3, storage='sqlite3')
    write_long_bag(root / 'day2' / 'c', sets=2)
    shutil.copy(root / 'day2' / 'c' / 'c.mcap', root / 'loose.mcap')
    (root / 'notes.txt').write_text('not a bag')
    return root


def test_find_bags_in_folders_globs_and_files(fleet):
    """Folders are searched recursively, globs expand, each bag comes once."""
    bags, problems = find_bags([str(fleet)])
    assert [b.relative_to(fleet).as_posix() for b in bags] == [
        'day1/a', 'day1/b', 'day2/c', 'loose.mcap']
    assert problems == []
    bags, problems = find_bags([str(fleet / 'day1' / '*'), str(fleet / 'day1' / 'a'),
                                str(fleet / 'nope'), str(fleet / 'zz*'),
                                str(fleet / 'notes.txt')])
    assert [b.name for b in bags] == ['a', 'b']
    assert [p.split(': ', 1)[1] for p in problems] == [
        'no such bag or folder', 'the pattern matches nothing',
        'no rosbag2 bag (a folder with metadata.yaml, or a .mcap or .db3 file) found there']
    assert is_bag(fleet / 'loose.mcap') and not is_bag(fleet / 'day1')


def test_split_sets_covers_every_set_once():
    """Chunks are contiguous, the last one open (to the end or the limit)."""
    assert split_sets(5, 8) == (SetRange(0, None),)
    assert split_sets(23, 5) == (SetRange(0, 5), SetRange(5, 10), SetRange(10, 15),
                                 SetRange(15, 20), SetRange(20, None))
    assert split_sets(23, 10, limit=12) == (SetRange(0, 10), SetRange(10, 12))
    assert split_sets(23, 30, limit=12) == (SetRange(0, 12),)
    with pytest.raises(ValueError, match='chunk_sets'):
        split_sets(3, 0)
    assert split_sets(256) == (SetRange(0, None),)
    assert split_sets(257) == (SetRange(0, 256), SetRange(256, None))
    ranges = split_sets(18_000)  # a 10-minute 30 Hz bag: 16 units of 1,125 sets
    assert len(ranges) == 16 and ranges[1] == SetRange(1125, 2250)


def test_plan_names_bounds_and_errors(fleet, tmp_path):
    """A bag's plan: its name, set bound and ranges; a bad or clashing one an error."""
    broken = tmp_path / 'broken'
    write_long_bag(broken, sets=2)
    data = (broken / 'broken.mcap').read_bytes()
    (broken / 'broken.mcap').write_bytes(data[:len(data) // 2])
    bags = [fleet / 'day1' / 'a', fleet / 'day2' / 'c', broken, fleet / 'loose.mcap',
            tmp_path / 'c']
    write_long_bag(tmp_path / 'c', sets=1)
    plans = plan_bags(bags, chunk_sets=3)
    assert [p.output_name for p in plans] == ['a', 'c', 'broken', 'loose', 'c']
    assert plans[0].max_sets == 4 and plans[0].ranges == (SetRange(0, 3), SetRange(3, None))
    assert plans[1].ranges == (SetRange(0, None),) and plans[1].error is None
    assert 'corrupt or truncated' in plans[2].error and not plans[2].ranges
    assert 'taken by' in plans[4].error
    assert max_sets(fleet / 'day1' / 'b') == 3


def test_digest_follows_content(fleet, tmp_path):
    """The digest is the same for a copy and changes with one byte."""
    copy = tmp_path / 'a'
    shutil.copytree(fleet / 'day1' / 'a', copy)
    assert bag_digest(copy) == bag_digest(fleet / 'day1' / 'a')
    data = bytearray((copy / 'a.mcap').read_bytes())
    data[len(data) // 2] ^= 1
    (copy / 'a.mcap').write_bytes(bytes(data))
    assert bag_digest(copy) != bag_digest(fleet / 'day1' / 'a')


def test_record_check_refuses_what_does_not_match(fleet, tmp_path):
    """Complete only with the same input digest, settings and message counts."""
    out = tmp_path / 'out'
    shutil.copytree(fleet / 'day2' / 'c', out)
    counts = {'/cam/left/camera_info': 2, '/cam/right/camera_info': 2,
              '/cam/left/image_rect': 2, '/cam/right/image_rect': 2}
    assert check_complete(out, 'd', {})[1].endswith('has no batch record (dr_stereo_batch.json)')
    write_record(out, {'input_digest': 'd', 'settings': {'x': 1}, 'outputs_written': counts})
    assert read_record(out)['record_version'] == 1
    assert check_complete(out, 'd', {'x': 1}) == (True, '')
    assert 'digest differs' in check_complete(out, 'e', {'x': 1})[1]
    assert 'settings' in check_complete(out, 'd', {'x': 2})[1]
    write_record(out, {'input_digest': 'd', 'settings': {'x': 1},
                       'outputs_written': dict(counts, **{'/cam/left/image_rect': 3})})
    assert 'its record says' in check_complete(out, 'd', {'x': 1})[1]


def test_merged_report_counts_stream_skips_once():
    """Sets add up; unmatched images and time jumps are the last (whole-bag) unit's."""
    def part(pairs, processed, skipped, read):
        report = ReplayReport('in', 'part', storage='mcap', pairs=pairs, processed=processed,
                              outputs_written={'/d': processed}, skipped=skipped,
                              messages_read={'/l': read}, network_ms=10.0 * pairs,
                              warnings=['w'])
        return report.to_dict()

    merged = merge_reports([part(3, 2, {'size_mismatch': 1, 'unmatched_image': 1}, 3),
                            part(2, 2, {'unmatched_image': 4}, 9)], 'out')
    assert (merged.pairs, merged.processed, merged.outputs_written) == (5, 4, {'/d': 4})
    assert merged.skipped == {'size_mismatch': 1, 'unmatched_image': 4}
    assert merged.messages_read == {'/l': 9} and merged.warnings == ['w']
    assert merged.network_ms == pytest.approx((30 * 2 + 20 * 2) / 4)
