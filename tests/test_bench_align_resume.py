"""bench_align.py's bookkeeping, without ROS: every finished trial is kept at once, and a run
stopped part-way (--resume) goes on where it stopped, running only the trials not yet measured."""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))

import bench_align as ba  # noqa: E402


def fake_cell(monkeypatch, ran):
    """Scenes from the draw's rng alone and trials that only record that they ran."""
    view = ba.UserView(50.0, 20.0, 30.0, 10.0, 30.0, 10.0, 40.0, False)
    monkeypatch.setattr(ba, 'examine', lambda params: ('', view))

    def run_trial(scene, loop, rtf, out, preset=None):
        ran.append(scene['seed'])
        return dict(outcome='ALIGNED', success=True, inserted=True, positions=2, probe_moves=2,
                    lateral_error_m=1e-5 * len(ran), duration_s=10.0, wall_s=5.0, total_wall_s=6.0,
                    swept_angle_rad=1.6)
    monkeypatch.setattr(ba, 'run_trial', run_trial)
    monkeypatch.setattr(ba, 'plot', lambda rows, loops, path: path)


def test_a_stopped_run_resumes_with_the_trials_it_has_not_measured(monkeypatch, tmp_path):
    ran = []
    fake_cell(monkeypatch, ran)
    rows = tmp_path / 'rows.jsonl'
    args = ['--trials', '3', '--loops', 'product', '--out', str(tmp_path), '--rows', str(rows)]
    ba.main([*args, '--only', '0,1'])  # a run that stopped after two trials
    first = [json.loads(line) for line in rows.read_text().splitlines()]
    assert [r['trial'] for r in first] == [0, 1]
    assert all(r['commit'] and r['machine'] and r['load'] == 0 for r in first)
    rows.write_text(rows.read_text() + '{"trial": 2, "lo')  # a write the stop cut short
    ran.clear()
    ba.main([*args, '--resume'])
    assert len(ran) == 1, 'only trial 2 runs again'
    kept = [json.loads(line) for line in rows.read_text().splitlines() if line.endswith('}')]
    assert sorted(r['trial'] for r in kept) == [0, 1, 2]
    results = json.loads((tmp_path / 'results.json').read_text())
    assert [r['trial'] for r in results] == [0, 1, 2]
    assert results[0]['lateral_error_m'] == first[0]['lateral_error_m']  # taken, not measured again


def test_rows_of_another_load_or_preset_are_not_taken(monkeypatch, tmp_path):
    ran = []
    fake_cell(monkeypatch, ran)
    rows = tmp_path / 'rows.jsonl'
    args = ['--trials', '2', '--loops', 'product', '--out', str(tmp_path), '--rows', str(rows)]
    ba.main(args)
    ran.clear()
    monkeypatch.setattr(ba, 'CpuLoad', _NoLoad)
    ba.main([*args, '--resume', '--load', '1'])
    assert len(ran) == 2, 'an unloaded row does not stand for a loaded one'
    assert np.isfinite([json.loads(line)['load'] for line in rows.read_text().splitlines()]).all()


class _NoLoad:
    def __init__(self, procs, seconds):
        self.procs = procs

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def describe(self):
        return f'load: {self.procs} busy process(es) (not started in this test)'
