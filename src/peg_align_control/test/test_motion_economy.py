"""Fewer moves for the same accuracy (docs/design.md section 6.8), on the synthetic pinhole cell:
the product's loop, whose J is kept for the goal, against the paper's, on 40 mounts."""

import math
from dataclasses import replace

import numpy as np
import pytest
from synthetic_cell import CameraMount, default_cell
from test_alignment import align, random_cell

from peg_align_control.alignment import AlignmentSettings, run_alignment
from peg_align_control.alignment_condition import StopRule
from peg_align_control.image_jacobian import KeptJacobian
from peg_align_control.product_loop import SENSE_NOISE_FACTOR
from peg_align_control.protocols import Method, Outcome, Phase

PRODUCT = AlignmentSettings(insert=False)
PAPER = replace(PRODUCT, method=Method.PAPER, stop_rule=StopRule.PAPER)
MOUNTS = 40


def run(settings):
    out = []
    for seed in range(MOUNTS):
        cell = random_cell(seed, noise_px=0.05)
        result = align(cell, settings)
        out.append((result.outcome, cell.lateral_error_m(), result.probe_moves, result.swept_rad))
    return out


@pytest.fixture(scope='module')
def loops():
    return {name: run(settings) for name, settings in
            (('product', PRODUCT), ('paper', PAPER))}


def median(rows, k):
    return float(np.median([row[k] for row in rows]))


def test_every_loop_aligns_every_mount(loops):
    for name, rows in loops.items():
        assert [row[0] for row in rows] == [Outcome.ALIGNED] * MOUNTS, name


def test_the_kept_jacobian_probes_once_where_the_paper_probes_at_every_position(loops):
    product, paper = loops['product'], loops['paper']
    assert median(product, 2) <= 2 < median(paper, 2)
    assert max(row[2] for row in product) <= 4  # a re-probe at most once
    assert sum(row[2] for row in product) <= sum(row[2] for row in paper) / 2


def test_the_product_loop_turns_joint_6_less(loops):
    product, paper = loops['product'], loops['paper']
    assert median(product, 3) <= math.pi < median(paper, 3)


def test_more_accurate_than_the_paper(loops):
    product, paper = loops['product'], loops['paper']
    assert max(row[1] for row in product) < 0.2e-3
    assert median(product, 1) < median(paper, 1)


def test_a_last_step_whose_hole_then_shows_hidden_stands_uncorrected():
    cell, notes = random_cell(3, noise_px=0.05), []
    s = cell.state

    def hide_the_aligned_hole(fb):
        notes.append(fb.message)
        if fb.phase == Phase.STEPPING and fb.last_size_px2 <= 1.0 and cell.peg_image is None:
            # the peg's tip over the axis image: where the last step puts the hole
            axis = cell.mount.project(cell.hole[0], cell.hole[1], s.z, cell.state.theta6, cell.hole)
            cell.peg_image = (tuple(axis - 1.0), tuple(axis + 1.0), 3.0)

    result = align(cell, PRODUCT, on_feedback=hide_the_aligned_hole)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert any('the last step is not corrected' in n for n in notes)
    assert cell.lateral_error_m() < 0.3e-3


def test_a_camera_knocked_after_the_first_sweep_has_its_jacobian_probed_afresh():
    # Turned 40 deg about its optical axis after the first sweep: the kept J is then wrong, the
    # step lands far from where it predicted, and J is probed where it landed.
    cell, notes = random_cell(2, noise_px=0.05), []

    def knock(fb):
        notes.append(fb.message)
        if fb.position == 1 and fb.phase == Phase.FITTING and not hasattr(cell, 'knocked'):
            cell.knocked = True
            cell.mount = replace(cell.mount, roll_rad=cell.mount.roll_rad + math.radians(40))

    result = align(cell, PRODUCT, on_feedback=knock)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert any('probing J afresh' in n for n in notes), notes
    assert result.probe_moves >= 4 and cell.lateral_error_m() < 0.2e-3


def test_a_noise_sized_first_ellipse_teaches_no_turn_sense(monkeypatch):
    # 1 px of tracking noise, 1 mm from the hole: the first ellipse is noise; the sense stays
    # unknown (J is then probed where needed) rather than learned at random. What the loop asks
    # of the kept J is recorded: every request to carry it to another angle finds no sense.
    rng = np.random.default_rng(5)
    cell = default_cell(1.0, 5, CameraMount.random(rng), start_offset_m=0.001)
    carried, senses = KeptJacobian.at, []

    def recorded(kept, theta6):
        senses.append(kept.sense)
        return carried(kept, theta6)

    monkeypatch.setattr(KeptJacobian, 'at', recorded)
    u, v = cell.project(cell.state)
    result = run_alignment(cell, cell, u, v, PRODUCT)
    assert result.outcome == Outcome.ALIGNED, result.message
    first_radius_px = math.sqrt(result.positions[0].size_px2 / math.pi)
    assert first_radius_px < SENSE_NOISE_FACTOR * 1.0, first_radius_px  # noise-sized, as set up
    assert senses and set(senses) == {0}, senses  # asked for, never known
    assert result.probe_moves >= 2 * len(result.positions), result.probe_moves  # probed where needed
    assert cell.lateral_error_m() < 3e-3  # the noise's own limit here (~1.16 mm/px)


@pytest.mark.parametrize('seed', [0, 2, 3])  # mounts whose last step needs corrections
def test_a_last_step_correction_that_takes_the_feature_away_is_undone(monkeypatch, seed):
    # The kept J carried to the last step's angle the wrong way (a turn sense learned from a bad
    # probe, as a stalled simulator can give): each correction would take the feature further
    # from the axis image, and the peg would go down beside the hole. The correction that made it
    # worse is undone, and the last step stands where the feature came nearest.
    cell, notes, wrong = random_cell(seed, noise_px=0.05), [], []
    carried = KeptJacobian.at

    def carried_the_wrong_way(kept, theta6):
        return carried(replace(kept, sense=-kept.sense) if wrong and kept.sense else kept, theta6)

    def at_the_last_step(fb):
        notes.append(fb.message)
        if fb.phase == Phase.STEPPING and fb.last_size_px2 <= 1.0:
            wrong.append(True)

    monkeypatch.setattr(KeptJacobian, 'at', carried_the_wrong_way)
    result = align(cell, PRODUCT, on_feedback=at_the_last_step)
    assert result.outcome == Outcome.ALIGNED, result.message
    assert wrong, 'no last step was made'
    assert any('was undone' in n for n in notes), notes
    assert 'was undone' in result.message, result.message
    assert cell.lateral_error_m() < 0.2e-3
