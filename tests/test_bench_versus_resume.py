"""bench_versus.py's bookkeeping, without ROS: a long run taken up again (--resume, --remeasure), and
the scene draws left out because a user could not start there."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))

import bench_versus as bv  # noqa: E402


def scene_rows(index, commit, methods=bv.METHODS, done=True, marked=True):
    base = dict(preset='plain', scene_index=index, scene={'seed': index}, commit=commit)
    rows = []
    if 'calibrated' in methods:
        rows.append({**base, 'kind': 'calibration', 'views': 12})
    if 'taught' in methods:
        rows.append({**base, 'kind': 'teaching', 'taught_px': [1.0, 2.0]})
    rows += [{**base, 'kind': 'goal', 'method': m, 'bump_deg': d, 'bump_mm': d}
             for d in (0.0, 2.0) for m in methods]
    if done:
        rows.append({**base, 'kind': 'scene_done', **({'methods': list(methods)} if marked else {})})
    return rows


def goals(rows, method):
    return [(r['scene_index'], r['commit']) for r in rows if r['kind'] == 'goal' and r['method'] == method]


def test_a_scene_that_did_not_end_is_dropped_and_a_finished_one_kept():
    rows = scene_rows(0, 'old', marked=False) + scene_rows(1, 'old', done=False)
    rows.append(dict(preset='plain', scene_index=1, kind='error', message='scene abandoned'))
    kept, have = bv.resume(rows, set(), 'new')
    assert have == {('plain', 0): set(bv.METHODS)}
    assert {r['scene_index'] for r in kept} == {0}
    assert sum(r['kind'] == 'scene_done' for r in kept) == 1


def test_remeasure_drops_only_the_chosen_method_measured_on_another_commit():
    rows = scene_rows(0, 'old', marked=False) + scene_rows(1, 'old')
    kept, have = bv.resume(rows, {'product'}, 'new')
    assert have == {('plain', 0): {'calibrated', 'taught'}, ('plain', 1): {'calibrated', 'taught'}}
    assert goals(kept, 'product') == []
    assert len(goals(kept, 'calibrated')) == len(goals(kept, 'taught')) == 4
    assert sum(r['kind'] in ('calibration', 'teaching') for r in kept) == 4  # A's and B's set-up rows stay
    marks = [r for r in kept if r['kind'] == 'scene_done']
    assert [(r['scene_index'], r['methods'], r['scene']) for r in marks] == [
        (0, ['calibrated', 'taught'], {'seed': 0}), (1, ['calibrated', 'taught'], {'seed': 1})]


def test_a_remeasured_scene_is_done_again_and_not_measured_a_third_time():
    first, _ = bv.resume(scene_rows(0, 'old'), {'product'}, 'new')
    rows = first + scene_rows(0, 'new', methods=('product',))
    kept, have = bv.resume(rows, {'product'}, 'new')
    assert have == {('plain', 0): set(bv.METHODS)}
    assert goals(kept, 'product') == [(0, 'new'), (0, 'new')]
    assert [r['methods'] for r in kept if r['kind'] == 'scene_done'] == [list(bv.METHODS)]
    # A remeasure cut short (no scene_done for the product) leaves the product to do, its rows gone.
    kept, have = bv.resume(first + scene_rows(0, 'new', methods=('product',), done=False), {'product'}, 'new')
    assert have == {('plain', 0): {'calibrated', 'taught'}} and goals(kept, 'product') == []


def test_methods_and_scene_indices_are_parsed_or_refused():
    assert bv._methods('taught,product') == ['product', 'taught']
    assert bv._indices('0,3,7-9') == {0, 3, 7, 8, 9}
    for bad in ('product,calibration', ''):
        with pytest.raises(Exception, match='subset of product,calibrated,taught'):
            bv._methods(bad)
    with pytest.raises(Exception, match='like 0,3,7-9'):
        bv._indices('seven')


def test_the_draws_left_out_are_counted_with_their_reasons(monkeypatch):
    import bench_align

    verdicts = iter(['start unreachable', '', 'start unreachable', 'target hole not in the first frame', ''])
    monkeypatch.setattr(bench_align, 'examine', lambda params: (next(verdicts), None))
    rng, redrawn = np.random.default_rng(7), {}
    first, _ = bench_align.user_scene(rng, {}, redrawn)
    second, _ = bench_align.user_scene(rng, {}, redrawn)
    assert first != second
    assert redrawn == {'start unreachable': 2, 'target hole not in the first frame': 1}
    assert bench_align.redrawn_summary(2, redrawn) == (
        'scenes drawn: 5; drawn again (3): 2 x start unreachable, 1 x target hole not in the first frame')


def test_the_report_names_the_draws_the_rows_scenes_left_out():
    scenes, redrawn = bv.drawn_scenes('plain', 3, 1)
    rows = [dict(preset='plain', scene_index=i, scene=s, kind='goal') for i, s in enumerate(scenes)]
    lines = bv.draws(rows, 1)
    again = sum(redrawn.values())
    assert lines[1].startswith(f'plain: scenes drawn: {3 + again}; drawn again ({again}): ')
    assert all(f'{n} x {why}' in lines[1] for why, n in redrawn.items())
    assert len(lines) == 2
    rows[1] = {**rows[1], 'scene': {**scenes[1], 'seed': scenes[1]['seed'] + 1}}
    assert 'not the ones rng seed 1 draws' in bv.draws(rows, 1)[2]
