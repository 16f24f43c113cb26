"""dr-stereo-batch's command line: usage errors and a batch with nothing to run."""

import json

from dr_stereo_ros.commands.batch import build_parser, main
import pytest


@pytest.mark.parametrize('options, message', [
    (['--workers', '0'], '--workers must be >= 1'),
    (['--threads', '0'], '--threads must be >= 1'),
    (['--limit', '0'], '--limit must be >= 1'),
    (['--chunk-sets', '0'], '--chunk-sets must be >= 1'),
    (['--storage', 'zip'], "invalid choice: 'zip'"),
])
def test_usage_errors(tmp_path, capsys, options, message):
    """Bad values are usage errors (exit 2) that name the option."""
    with pytest.raises(SystemExit) as info:
        main([str(tmp_path), '--output-dir', str(tmp_path / 'out')] + options)
    assert info.value.code == 2
    assert message in capsys.readouterr().err


def test_replay_options_and_defaults():
    """The replay options are there, with replay's defaults; --ray takes an optional address."""
    args = build_parser().parse_args(['a', 'b', '--output-dir', 'o', '--ray'])
    assert (args.inputs, args.threads, args.ray, args.workers) == (['a', 'b'], None,
                                                                   '', None)
    for option in ('params_file', 'device', 'preview', 'limit', 'storage', 'output_namespace',
                   'left_topic', 'right_info_topic', 'json', 'no_progress', 'resume'):
        assert hasattr(args, option)
    assert build_parser().parse_args(['a', '--output-dir', 'o', '--ray', 'auto']).ray == 'auto'
    assert build_parser().parse_args(['a', '--output-dir', 'o']).ray is None


def test_inputs_without_bags_fail_without_starting_workers(tmp_path, capsys):
    """Nothing to run: every input reported, exit 1, no engine started."""
    (tmp_path / 'empty').mkdir()
    code = main([str(tmp_path / 'nope'), str(tmp_path / 'empty'), '--output-dir',
                 str(tmp_path / 'out'), '--json'])
    report = json.loads(capsys.readouterr().out)
    assert code == 1
    assert report['engine'] == 'no engine started: nothing to do'
    assert report['counts'] == {'done': 0, 'complete': 0, 'failed': 2}
    assert [b['error'].split(': ', 1)[1] for b in report['bags']] == [
        'no such bag or folder',
        'no rosbag2 bag (a folder with metadata.yaml, or a .mcap or .db3 file) found there']
