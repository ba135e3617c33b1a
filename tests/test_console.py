"""The operator console in a real browser: Debian's headless Chromium loads the page of the
installed `console` (started by `launcher --console`), sees frames and the candidate holes,
clicks the target hole, follows the alignment to its outcome and checks it against the action's
result; and every bad input a user can cause gets its answer without breaking anything."""

import json
import math
import shutil
import socket
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile

sys.path.insert(0, str(Path(__file__).parent / 'helpers'))

from browser import Browser, chromium  # noqa: E402

from harness import (  # noqa: E402
    align_action,
    executable_path,
    get_parameters,
    goal_result,
    launch_file_nodes,
    send_goal,
    sim_truth,
    spin_until,
    wait_future,
)

needs_browser = pytest.mark.skipif(chromium() is None,
                                   reason='no chromium: tools/setup.sh installs it as root')
REPO = Path(__file__).resolve().parents[1]
SCREENSHOT = REPO / 'out' / 'console' / 'mid_alignment.png'  # the README's picture comes from here
CANDIDATE_RGB = (0, 187, 221)  # index.html's colour of a candidate's ring (#0bd)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def request(url, method='GET', body=None, content_type='application/json', origin=None):
    """(status, JSON answer or text) of one HTTP request, errors included."""
    data = body.encode() if isinstance(body, str) else body
    headers = {'Content-Type': content_type, **({'Origin': origin} if origin else {})}
    req = urllib.request.Request(url, data=data, method=method, headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=10) as answer:
            status, text = answer.status, answer.read().decode()
    except urllib.error.HTTPError as err:
        status, text = err.code, err.read().decode()
    try:
        return status, json.loads(text)
    except ValueError:
        return status, text


def text_of(browser, element_id):
    return browser.eval(f'document.getElementById({json.dumps(element_id)}).textContent')


def page_point(browser, u, v):
    """Page coordinates (CSS px) of image pixel (u, v) on the console's canvas."""
    return browser.eval(f'''(() => {{
        const c = document.getElementById("view"), r = c.getBoundingClientRect();
        const zoom = c.clientWidth / window.consoleState.image.width;  // CSS px per image pixel
        return [r.left + c.clientLeft + ({u} + 0.5) * zoom, r.top + c.clientTop + ({v} + 0.5) * zoom];
    }})()''')


def candidate_pixels(browser) -> int:
    """Canvas pixels in the candidates' ring colour: the candidates are drawn."""
    rgb = ', '.join(map(str, CANDIDATE_RGB))
    return browser.eval(f'''(() => {{
        const c = document.getElementById("view");
        const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
        const [r, g, b] = [{rgb}]; let n = 0;
        for (let i = 0; i < d.length; i += 4)
            if (Math.abs(d[i] - r) < 40 && Math.abs(d[i + 1] - g) < 40 && Math.abs(d[i + 2] - b) < 40) n++;
        return n;
    }})()''')


def open_page(url, candidates=True) -> Browser:
    """A browser on the page, frames arriving (and candidates, unless an alignment runs: they
    move with the arm and are detected again after it)."""
    browser = Browser()
    try:
        browser.goto(url)
        wanted = ' && window.consoleState.candidates.length > 0' if candidates else ''
        browser.wait_for('window.consoleFrames > 3' + wanted, 30.0, 'camera frames on the page')
    except Exception:
        browser.close()
        raise
    return browser


def far_from_holes(candidates, width, height):
    """The image pixel farthest from every candidate (a click on no hole)."""
    grid = [(u, v) for u in range(5, width - 5, 4) for v in range(5, height - 5, 4)]
    return max(grid, key=lambda p: min(math.dist(p, (c['u'], c['v'])) for c in candidates))


@needs_browser
def test_the_console_page_shows_the_camera_starts_an_alignment_from_a_click_and_survives_bad_input(
        launch, ros_node, tmp_path):
    from peg_align_control import names
    from peg_align_control.protocols import outcome_name
    from peg_align_interfaces.action import Align
    from peg_align_interfaces.msg import AlignResult

    published = []
    ros_node.create_subscription(AlignResult, names.RESULT_TOPIC, published.append,
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    port = free_port()
    url = f'http://127.0.0.1:{port}'
    graph = launch(None, 'launcher', command=[
        str(executable_path('peg_align_bringup', 'launcher')), '--console',
        '--log-dir', str(tmp_path / 'logs'),
        '-p', 'console.enable_motion=true', '-p', f'console.port={port}',
        '-p', 'puma_sim_node.real_time_factor=2.0'])
    graph.wait_for_output('graph ready', timeout=240.0)
    assert f'console ready: {url}/ (motion enabled)' in graph.output()

    tab = open_page(url + '/')
    browsers = [tab]
    try:
        # Frames arrive and the candidates are drawn over them.
        frames = tab.eval('window.consoleFrames')
        time.sleep(2.0)
        fps = (tab.eval('window.consoleFrames') - frames) / 2.0
        print(f'frames on the page: {fps:.1f} a second (the page says {text_of(tab, "fps")})')
        assert tab.eval('window.consoleFrames') > frames
        state = tab.eval('window.consoleState')
        assert int(text_of(tab, 'candidates-count')) == len(state['candidates']) > 0
        assert candidate_pixels(tab) > 50 * len(state['candidates'])
        assert 'Motion enabled' in text_of(tab, 'mode')

        # A click far from every hole: the reason on the page, no goal.
        width, height = state['image']['width'], state['image']['height']
        tab.click(*page_point(tab, *far_from_holes(state['candidates'], width, height)))
        tab.wait_for('document.getElementById("notice").textContent.includes("no hole within")', 10.0,
                     'the refusal of a click on no hole')
        assert tab.eval('window.consoleState.alignment') is None

        # Malformed requests to the endpoints: each answered with a reason, nothing breaks.
        answers = {
            'not JSON': request(url + '/api/align', 'POST', '{"u": 1,'),
            'no v': request(url + '/api/align', 'POST', '{"u": 10}'),
            'a string u': request(url + '/api/align', 'POST', '{"u": "10", "v": 5}'),
            'a bad stop rule': request(url + '/api/align', 'POST',
                                       '{"u": 10, "v": 5, "stop_rule": "fast"}'),
            'too large': request(url + '/api/align', 'POST',
                                 '{"u": 1, "v": 2, "x": "' + 'a' * 10000 + '"}'),
            'GET of an action': request(url + '/api/align'),
            'an unknown path': request(url + '/api/nothing'),
            'a cancel with nothing running': request(url + '/api/cancel', 'POST', ''),
            'plain text': request(url + '/api/align', 'POST', '{"u": 10, "v": 5}', 'text/plain'),
            'another site': request(url + '/api/align', 'POST', '{"u": 10, "v": 5}',
                                    origin='http://evil.example'),
        }
        expected = {'not JSON': (400, 'not JSON'), 'no v': (400, 'v must be a finite number'),
                    'a string u': (400, 'u must be a finite number'),
                    'a bad stop rule': (400, 'stop_rule must be'), 'too large': (413, 'larger than'),
                    'GET of an action': (405, ''), 'an unknown path': (404, ''),
                    'a cancel with nothing running': (409, 'no alignment of this console is running'),
                    'plain text': (415, 'must be application/json'), 'another site': (403, 'cross-origin')}
        for name, (status, answer) in answers.items():
            assert status == expected[name][0], (name, status, answer)
            said = answer['error'] if isinstance(answer, dict) else answer
            assert expected[name][1] in said, (name, answer)
        assert request(url + '/api/state')[0] == 200

        # The simulator's truth says where the target hole is in the image (the operator's eyes).
        target = get_parameters(ros_node, '/puma_sim_node', ['target_hole'])[0]

        def click_target(page):
            hole = sim_truth(ros_node, target).holes[target]
            page.wait_for('window.consoleState.candidates.length > 0', 10.0, 'the candidates again')
            page.click(*page_point(page, hole.u, hole.v))
            return hole

        # An alignment without insertion, canceled from the page while it sweeps.
        tab.eval('document.getElementById("insert").checked = false')
        click_target(tab)
        tab.wait_for('window.consoleState.alignment?.phase === "sweeping"', 30.0, 'the first sweep')
        assert not tab.eval('window.consoleState.alignment.insert')
        tab.click(*tab.eval('(() => { const r = document.getElementById("cancel").getBoundingClientRect();'
                            ' return [r.left + r.width / 2, r.top + r.height / 2]; })()'))
        tab.wait_for('window.consoleState.result !== null', 30.0, 'the canceled outcome')
        canceled = Align.Result.OUTCOME_CANCELED
        assert spin_until(ros_node, lambda: published and published[-1].outcome == canceled, 10.0), \
            'the action did not end canceled'
        assert text_of(tab, 'outcome') == 'CANCELED'
        assert text_of(tab, 'outcome-message') == published[-1].message

        # A goal from elsewhere (align_client, another console) runs: align_server ends the page's
        # goal at once as invalid, and its reason reaches the page.
        action = align_action(ros_node)
        click_hole = sim_truth(ros_node, target).holes[target]
        other = send_goal(ros_node, action, feature_u=click_hole.u, feature_v=click_hole.v, insert=False)
        assert other.accepted
        click_target(tab)
        tab.wait_for('document.getElementById("notice").textContent.includes('
                     '"invalid goal: another alignment is running")', 15.0,
                     "align_server's refusal on the page")
        wait_future(ros_node, other.cancel_goal_async(), 10.0)
        goal_result(ros_node, other, 30.0)

        # The operator clicks the target hole, to align and insert.
        spin_until(ros_node, lambda: len(published) >= 2, 5.0)
        results_before = len(published)
        tab.eval('document.getElementById("insert").checked = true')
        hole = click_target(tab)
        tab.wait_for('window.consoleState.alignment && window.consoleState.alignment.accepted', 20.0,
                     'the goal accepted')

        # A second tab sees the same alignment and cannot start another.
        second = open_page(url + '/', candidates=False)
        browsers.append(second)
        assert second.eval('window.consoleState.alignment.running')
        second.click(*page_point(second, hole.u, hole.v))
        second.wait_for('document.getElementById("notice").textContent.includes("an alignment is running")',
                        10.0, 'the refusal of a second goal')
        status, answer = request(url + '/api/align', 'POST', json.dumps({'u': hole.u, 'v': hole.v}))
        assert status == 409 and 'an alignment is running' in answer['error']

        # The ellipses shrink on the page: the first fit and its samples, then a screenshot.
        tab.wait_for('window.consoleState.fits.length > 0 && window.consoleState.samples.length > 10',
                     120.0, 'a fitted image-ellipse and its samples on the page')
        tab.wait_for('(window.consoleState.alignment.position >= 2 '
                     '&& window.consoleState.samples.length > 10) || !window.consoleState.alignment.running',
                     120.0, "the second position's sweep")
        tab.wait_for('window.consoleState.mask_seq > 0', 30.0, "the peg's self-mask on the page")
        shot = tab.screenshot(tmp_path / 'mid_alignment.png')
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, SCREENSHOT)
        print(f'screenshot mid-alignment: {SCREENSHOT}')

        # The first tab's browser goes away mid-alignment; the alignment goes on, a new page shows it.
        tab.close()
        browsers.remove(tab)
        again = open_page(url + '/', candidates=False)
        browsers.append(again)
        again.wait_for('window.consoleState.result !== null', 240.0, 'the outcome on the page')
        assert spin_until(ros_node, lambda: len(published) > results_before, 10.0), 'no /align/result'
        result = published[-1]
        assert text_of(again, 'outcome') == outcome_name(result.outcome) == 'ALIGNED', \
            text_of(again, 'outcome-message')
        assert text_of(again, 'outcome-message') == result.message
        rows = again.eval('[...document.querySelectorAll("#positions tr")].map(r => '
                          '[...r.children].map(c => c.textContent))')
        assert len(rows) == len(result.positions) > 0
        for row, record in zip(rows, result.positions):
            assert int(row[0]) == record.position
            np.testing.assert_allclose([float(row[1]), float(row[2])], [record.x * 1e3, record.y * 1e3],
                                       atol=0.006)
            if math.isfinite(record.size_px2):
                assert float(row[3]) == pytest.approx(record.size_px2, abs=6e-4)
        totals = f'{len(result.positions)} positions, {result.probe_moves} probe moves'
        assert totals in text_of(again, 'totals')
        truth = sim_truth(ros_node, target)
        assert truth.inserted and truth.lateral_error < 0.5e-3, truth.verdict
        assert not again.eval('window.consoleState.alignment.running')
        assert again.eval('document.getElementById("cancel").disabled')
    finally:
        for browser in browsers:
            browser.close()
    assert graph.returncode is None, 'the graph stopped'
    assert 'Traceback' not in graph.output()
    assert 'Traceback' not in (tmp_path / 'logs' / 'console.log').read_text()


@needs_browser
def test_a_console_without_motion_is_view_only_and_bad_starts_are_refused(launch):
    """No graph at all: the page loads, says it is view only, and refuses a goal with that reason;
    a port that is taken and a port out of range stop the node with one clear line."""
    port = free_port()
    console = launch('peg_align_bringup', 'console', {'port': port})
    console.wait_for_output(f'console ready: http://127.0.0.1:{port}/ (view only)', timeout=60.0)
    with Browser() as page:
        page.goto(f'http://127.0.0.1:{port}/')
        page.wait_for('window.consoleState !== null', 20.0, 'the first state')
        assert 'view only' in text_of(page, 'mode') and 'enable_motion:=true' in text_of(page, 'mode')
        assert page.eval('window.consoleState.image.width') == 0  # no camera in this graph
    status, answer = request(f'http://127.0.0.1:{port}/api/align', 'POST', '{"u": 10, "v": 10}')
    assert status == 403 and 'view only' in answer['error']

    taken = launch('peg_align_bringup', 'console', {'port': port}, name='console_taken')
    assert spin_until_exit(taken, 60.0) == 1
    assert f'cannot serve on 127.0.0.1:{port}' in taken.output() and 'Traceback' not in taken.output()
    bad = launch('peg_align_bringup', 'console', {'port': 70000}, name='console_bad')
    assert spin_until_exit(bad, 60.0) == 2
    assert 'bad parameter' in bad.output() and 'Traceback' not in bad.output()
    assert console.returncode is None  # the first console still serves
    assert request(f'http://127.0.0.1:{port}/api/state')[0] == 200


def spin_until_exit(process, timeout_s):
    deadline = time.monotonic() + timeout_s
    while process.returncode is None and time.monotonic() < deadline:
        time.sleep(0.1)
    return process.returncode


def test_the_launch_file_starts_the_console_only_when_asked(monkeypatch):
    assert 'console' not in [n['name'] for n in launch_file_nodes(monkeypatch)]
    made = launch_file_nodes(monkeypatch, console='true')
    assert [(n['package'], n['executable'], n['name']) for n in made][-1] == (
        'peg_align_bringup', 'console', 'console')
    with pytest.raises(RuntimeError, match='no SROS2 enclave'):
        launch_file_nodes(monkeypatch, console='true', enclaves='true')
