"""The console's model and web side without ROS: requests, refusals, the state the page draws."""

import asyncio
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from peg_align_bringup import console_state as model

PAGE = Path(__file__).resolve().parents[1] / 'console' / 'index.html'
JSON = {'Content-Type': 'application/json'}


def test_align_requests_are_parsed_and_bad_ones_named():
    ok = model.parse_align_request({'u': 120, 'v': 88.5, 'stop_rule': 'paper', 'insert': False})
    assert ok == model.AlignRequest(120.0, 88.5, 'paper', False)
    assert model.parse_align_request({'u': 1, 'v': 2}) == model.AlignRequest(1.0, 2.0, 'noise-aware', True)
    bad = [([1, 2], 'JSON object'), ({'v': 2}, 'u must be'), ({'u': True, 'v': 2}, 'u must be'),
           ({'u': 'x', 'v': 2}, 'u must be'), ({'u': math.nan, 'v': 2}, 'u must be'),
           ({'u': 1, 'v': math.inf}, 'v must be'), ({'u': 1, 'v': 2, 'speed': 3}, "unknown field"),
           ({'u': 1, 'v': 2, 'stop_rule': 'fast'}, 'stop_rule must be'),
           ({'u': 1, 'v': 2, 'insert': 'yes'}, 'insert must be')]
    for body, reason in bad:
        with pytest.raises(model.BadRequest, match=reason):
            model.parse_align_request(body)


def _state(motion=True):
    state = model.ConsoleState(motion, select_radius_px=10.0)
    state.set_frame(np.zeros((242, 256), np.uint8))
    state.set_candidates([(100.0, 80.0, 2.5), (200.0, 150.0, 2.0)])
    return state


def test_a_click_may_start_a_goal_only_on_a_hole_with_motion_and_none_running():
    state = _state()
    assert state.may_start(model.AlignRequest(104.0, 83.0)) == (0, '')
    status, reason = state.may_start(model.AlignRequest(150.0, 110.0))
    assert status == 422 and 'no hole within 10 px' in reason and 'nearest is 58.3 px away' in reason
    assert state.may_start(model.AlignRequest(300.0, 10.0))[0] == 400
    assert model.ConsoleState(True, 10.0).may_start(model.AlignRequest(1, 1))[0] == 503
    assert _state(motion=False).may_start(model.AlignRequest(100.0, 80.0)) == (403, model.VIEW_ONLY)
    state.goal_sent(model.AlignRequest(100.0, 80.0))
    state.goal_answered(True)
    status, reason = state.may_start(model.AlignRequest(200.0, 150.0))
    assert status == 409 and 'an alignment is running' in reason
    assert state.snapshot()['candidates'] == []  # they moved with the arm: detected again after the goal
    state.finished({'outcome': 'ALIGNED'})
    state.set_candidates([(200.0, 150.0, 2.0)])
    assert state.may_start(model.AlignRequest(200.0, 150.0)) == (0, '')


def test_a_rejected_goal_is_not_running_and_its_reason_reaches_every_tab():
    state = _state()
    state.goal_sent(model.AlignRequest(100.0, 80.0))
    state.goal_answered(False, 'another alignment is running (one goal at a time)')
    snap = state.snapshot()
    assert not state.running and snap['alignment']['phase'] == 'rejected'
    assert snap['notice']['text'] == 'goal rejected: another alignment is running (one goal at a time)'


def test_a_goal_ended_as_invalid_is_over_and_its_reason_is_the_notice():
    state = _state()
    state.goal_sent(model.AlignRequest(100.0, 80.0))
    state.goal_answered(True)
    reason = 'invalid goal: another alignment is running (one goal at a time)'
    state.finished({'outcome': 'INVALID_GOAL', 'success': False, 'message': reason})
    snap = state.snapshot()
    assert not state.running and snap['notice']['text'] == reason


def test_the_state_follows_the_alignment_and_is_plain_json():
    state = _state()
    state.goal_sent(model.AlignRequest(100.0, 80.0))
    state.goal_answered(True)
    state.feedback(1, 1, 'sweeping', '', 0.400, 0.100, math.nan)
    coefficients = (10.0, 0.0, 100.0, 0.0, 10.0, 80.0)
    state.add_fit(7, False, True, coefficients, 314.0, 0.2, [(110.0, 80.0), (100.0, 90.0)])
    state.feedback(1, 4, 'stepping', 'a note', 0.400, 0.100, 314.0)
    state.feedback(2, 1, 'sweeping', '', 0.405, 0.097, 314.0)
    state.add_fit(7, True, True, coefficients, 314.0, 0.2, [])
    state.set_feature(101.0, 81.0, 4, 'behind the peg')
    snap = json.loads(json.dumps(state.snapshot(), allow_nan=False))  # NaN would not reach a browser
    a = snap['alignment']
    assert (a['position'], a['phase'], a['note'], a['last_size_px2']) == (2, 'sweeping', 'a note', 314.0)
    assert a['step_mm'] == pytest.approx([5.0, -3.0])
    assert snap['samples'] == []  # position 2's sweep has none yet; position 1's were cleared
    [fit] = snap['fits']
    assert fit['final'] and fit['center'] == [100.0, 80.0]
    assert fit['points'][0] == pytest.approx([110.0, 80.0])  # t = 0: (a + c, d + f)
    assert snap['feature'] == {'u': 101.0, 'v': 81.0, 'state': 'occluded', 'message': 'behind the peg'}
    assert snap['image'] == {'width': 256, 'height': 242, 'seq': 1}


def test_the_result_summary_is_the_positions_table():
    row = SimpleNamespace(position=1, x=0.4, y=0.1, size_px2=math.nan, rms_px=0.1, swept_angle=math.pi / 2,
                          step_x=0.002, step_y=-0.001)
    r = model.result_summary('ALIGNED', True, 'aligned', [row], 2, math.pi / 2, 12.0, 0.402, 0.099)
    assert r['positions'] == [{'position': 1, 'x_mm': 400.0, 'y_mm': 100.0, 'size_px2': None, 'rms_px': 0.1,
                               'swept_deg': 90.0, 'step_mm': [2.0, -1.0]}]
    json.dumps(r, allow_nan=False)


class _Actions:
    def __init__(self):
        self.started = []

    def start(self, request):
        self.started.append(request)
        return False, 'goal rejected: another alignment is running (one goal at a time)'

    def cancel(self):
        return False, 'no alignment of this console is running'


def test_the_web_side_answers_every_request_with_a_reason():
    from aiohttp.test_utils import TestClient, TestServer

    from peg_align_bringup.console_web import make_app

    state, actions = _state(), _Actions()

    async def run():
        async with TestClient(TestServer(make_app(state, actions, PAGE, max_fps=20))) as client:
            page = await client.get('/')
            assert page.status == 200 and 'peg_align console' in await page.text()
            answers = {}
            for name, body in [('not json', '{u: 1'), ('no v', '{"u": 1}'), ('far', '{"u": 150, "v": 110}'),
                               ('hole', '{"u": 100, "v": 80}'),
                               ('huge', '{"u": 1, "v": 2, "x": "' + 'a' * 5000 + '"}')]:
                r = await client.post('/api/align', data=body, headers=JSON)
                answers[name] = (r.status, (await r.json())['error'])
            for name, headers in [('plain text', {'Content-Type': 'text/plain'}),
                                  ('another site', {**JSON, 'Origin': 'http://evil.example'}),
                                  ('another name', {**JSON, 'Host': 'evil.example:8080'})]:
                r = await client.post('/api/align', data='{"u": 100, "v": 80}', headers=headers)
                answers[name] = (r.status, (await r.json())['error'])
            r = await client.post('/api/align', data='{"u": 1' + '0' * 400 + ', "v": 2}', headers=JSON)
            answers['a huge integer'] = (r.status, (await r.json())['error'])
            cancel = await client.post('/api/cancel', headers=JSON)
            frame = await client.get('/api/frame.jpg')
            mask = await client.get('/api/mask.png')
            async with client.ws_connect('/ws') as ws:
                first = json.loads((await ws.receive()).data)
                jpeg = (await ws.receive()).data
            return answers, cancel.status, frame, mask.status, first, jpeg

    answers, cancel, frame, mask, first, jpeg = asyncio.run(run())
    assert answers['not json'][0] == 400 and 'not JSON' in answers['not json'][1]
    assert answers['no v'] == (400, 'v must be a finite number of pixels, not None')
    assert answers['far'][0] == 422 and 'no hole within' in answers['far'][1]
    assert answers['hole'] == (409, 'goal rejected: another alignment is running (one goal at a time)')
    assert answers['huge'][0] == 413
    assert answers['plain text'][0] == 415  # what a cross-site form could send without asking first
    assert answers['another site'] == (403, 'cross-origin request from http://evil.example refused')
    status, reason = answers['another name']
    assert status == 403 and "not to Host 'evil.example:8080'" in reason
    assert answers['a huge integer'][0] == 400 and answers['a huge integer'][1].startswith('u must be')
    assert [(r.u, r.v) for r in actions.started] == [(100.0, 80.0)]  # only the click on a hole went out
    assert cancel == 409
    assert frame.status == 200 and frame.content_type == 'image/jpeg'
    assert mask == 404  # no mask learned
    assert first['candidates'][0] == {'u': 100.0, 'v': 80.0, 'radius': 2.5} and jpeg[:2] == b'\xff\xd8'
