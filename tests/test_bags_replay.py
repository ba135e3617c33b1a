"""CI replay of the recorded alignment (tests/data/alignment_default, see tests/data/README.md).

1. Offline, no ROS running: the pure modules (peg_align_vision.tracker, .self_mask, .sweep,
   .image_ellipse) run over the bag's images and joint states, as tracker_node runs them, and
   must give the recorded features and the recorded final image-ellipses.
2. Live: bag_play replays camera, joint states and clock into freshly started tracker_node and
   ellipse_fitter_node processes; the test makes the select and sweep calls the align server
   made, at the same points of the stream; the fitter's final ellipses must match the bag's.

Reconstructing the calls from the bag. The fitter copies every sample's (u, v) from a
FeaturePoint, so each final ellipse's samples are found, exactly, among the recorded
/tracker/feature messages: that gives the stamps it used. A sweep collects over intervals
(START..PAUSE, RESUME..STOP) judged by feature stamp, so the used stamps form runs of
consecutive processed frames, one run per interval: a run's first stamp is where START/RESUME
took effect, its last where PAUSE/STOP did. The selection is the frame before the first
recorded feature (the tracker publishes from the frame after select on), at the hole nearest
that feature.

Live timing. The fitter reads its (sim) clock when a call arrives, so the test pauses the player
(bag_play --pause-at) just before the first frame of a run, or just after the last frame of a
run and the joint state that brackets it, publishes /clock = that frame's stamp -/+ 1 ms (the
player is paused, so it is the only clock), makes the call, and resumes the player. The
interval boundaries then equal the original ones exactly.

Tolerance. With the same frames, selection and boundaries the computation is the same floating
point sequence, so the ellipses agree to ~1e-12. The one thing DDS can change is a camera frame
lost on the best-effort topic (replay on a loaded machine): the sweep then has fewer samples
(at most MAX_LOST_FRACTION of them; an overloaded CI machine can drop 35 of 125). The
tracker's position on a frame does not depend on which frames came before (checked: bit-equal
to 3e-14 px with 30% of the frames skipped), so every live sample must be one of the recorded ones (same
theta; u, v to 1e-9 px), and the live ellipse must be the fit of exactly those recorded samples, to
OFFLINE_TOL_PX.

Offline. The tracked positions must equal the recorded ones bit for bit, and fitting them with
the fitter's own theta (sample_theta) must give the recorded coefficients to 1e-6 px (theta
interpolated in float seconds differs by ~1e-10 rad between paths: 4e-9 px observed). The join
with the bag's joint states is held to the live tolerance instead: DDS may deliver the recorder
and the fitter different joint states at the edges (in the committed recording the join is
exact; in another, one sample of the last sweep can be one simulator step, 0.004 rad, off: 2e-5 px
on the coefficients).

The bag also holds the alignment's result (/align/result): its positions' sizes must be the
recorded final ellipses' sizes.
"""

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from rclpy.duration import Duration
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from harness import call_service, spin_until
from peg_align_bag_tools import bag_io
from peg_align_common import contract, vision_names
from peg_align_control import names as control_names
from peg_align_interfaces.msg import FeaturePoint, ImageEllipse
from peg_align_interfaces.srv import DetectFeatures, SelectFeature, SweepControl
from peg_align_vision import image_ellipse, self_mask, tracker
from peg_align_vision.sweep import JointAngleBuffer, SweepCollector
from peg_align_vision.translation import ToolPoseBuffer
from puma_sim import names as sim_names

BAG = Path(os.environ.get('PEG_ALIGN_REPLAY_BAG', Path(__file__).parent / 'data' / 'alignment_default'))
COEFFICIENTS = ('a', 'b', 'c', 'd', 'e', 'f')
OFFLINE_TOL_PX = 1e-6
MAX_LOST_FRACTION = 0.3
# Half speed: the tracker (self-mask, occlusion checks) needs more than a frame period per frame
# on a loaded 2-core machine, and a frame it is busy for is lost on the best-effort topic.
REPLAY_RATE = 0.5
# The replay starts this long before the select frame (the tracker needs images to select in)
# and ends this long after the last sweep's last frame.
WINDOW_MARGIN_NS = 1_000_000_000
# Interval edges are put this far outside the run's first and last frame (well under the
# camera's frame period): robust to either convention of the fitter's interval ends.
EDGE_NS = 1_000_000
THETA = contract.THETA_JOINT


@dataclass
class Recording:
    images: list  # (bag ns, stamp ns, Image)
    joints: list  # (bag ns, stamp ns, theta6)
    tools: list  # (stamp ns, PoseStamped)
    features: list  # (bag ns, stamp ns, FeaturePoint), in stamp order
    finals: list  # final, valid ImageEllipse messages
    result_ns: int  # bag ns of the goal's result: the peg is in the hole after it


def load(path=BAG) -> Recording:
    with bag_io.BagReader(path) as reader:
        def stamped(topic):
            return sorted(((t, bag_io.stamp_ns(m.header.stamp), m) for t, m in reader.decoded(topic)),
                          key=lambda x: (x[1], x[0]))
        joints = [(t, s, float(m.position[list(m.name).index(THETA)]))
                  for t, s, m in stamped(sim_names.JOINT_STATES_TOPIC)]
        tools = [(s, m) for _, s, m in stamped(contract.TOOL_POSE_TOPIC)]
        finals = [m for _, m in reader.decoded(vision_names.ELLIPSE_TOPIC) if m.final and m.valid]
        result_ns = min(m.timestamp_ns for m in reader.messages([control_names.RESULT_TOPIC]))
        return Recording(stamped(sim_names.IMAGE_TOPIC), joints, tools, stamped(vision_names.FEATURE_TOPIC),
                         finals, result_ns)


def seconds(ns: int) -> float:
    """ns -> s the way the fitter converts a stamp (sec + nanosec * 1e-9): same floats."""
    return ns // 10**9 + (ns % 10**9) * 1e-9


def pixels(msg) -> np.ndarray:
    rows = np.frombuffer(bytes(msg.data), np.uint8, count=msg.step * msg.height).reshape(msg.height, msg.step)
    return rows[:, :msg.width]


def sweep_runs(rec: Recording, ellipse) -> list[tuple[int, int]]:
    """(first, last) stamp ns of each collecting interval of the sweep, from its samples.

    The samples are found in the feature stream as the longest in-order blocks of equal (u, v).
    A stationary camera gives identical (u, v) on consecutive frames, so a block's end can be
    ambiguous by a few such frames; any choice gives the same samples, hence the same fit.
    """
    feats = [(s, (m.u, m.v) if m.state == FeaturePoint.STATE_TRACKING else None) for _, s, m in rec.features]
    samples = list(zip(ellipse.sample_u, ellipse.sample_v))
    runs, i, start = [], 0, 0
    while i < len(samples):
        best_len, best_p = 0, None
        for p in range(start, len(feats)):
            n = 0
            while i + n < len(samples) and p + n < len(feats) and feats[p + n][1] == samples[i + n]:
                n += 1
            if n > best_len:
                best_len, best_p = n, p
        assert best_len, f'sample {i} of sweep {ellipse.sweep_id} is not among the recorded features'
        runs.append((feats[best_p][0], feats[best_p + best_len - 1][0]))
        i, start = i + best_len, best_p + best_len
    return runs


def selection(rec: Recording):
    """(select frame's image message, pixel of the tracked hole) as the original run had them."""
    first = rec.features[0]
    before = [img for img in rec.images if img[1] < first[1]]
    return before[-1][2], (first[2].u, first[2].v)


def test_bag_holds_what_a_replay_needs():
    assert BAG.is_dir(), f'{BAG} is missing: see tests/data/README.md'
    with bag_io.BagReader(BAG) as reader:
        reader.verify()
        for topic in (sim_names.IMAGE_TOPIC, sim_names.JOINT_STATES_TOPIC, sim_names.CLOCK_TOPIC,
                      vision_names.FEATURE_TOPIC, vision_names.ELLIPSE_TOPIC):
            assert topic in reader.topics
        results = [m for _, m in reader.decoded(control_names.RESULT_TOPIC)]
    assert sum(p.stat().st_size for p in BAG.iterdir()) <= 10 * 2**20
    finals = load().finals
    assert len(finals) >= 2
    assert len(results) == 1 and results[0].success, results
    assert [p.size_px2 for p in results[0].positions] == [e.size_px2 for e in finals]


def test_offline_pure_modules_reproduce_the_recorded_features_and_ellipses():
    rec = load()
    frame_msg, (u0, v0) = selection(rec)
    config = tracker.TrackerConfig()
    best, _ = tracker.nearest(tracker.detect(pixels(frame_msg), config), u0, v0)
    # As tracker_node tracks: frame times, theta6 at each frame's stamp (the simulator publishes
    # a joint state at every frame's stamp), the tool pose interpolated there, a self-mask
    # learned anew from the select on.
    theta_at = {s: theta for _, s, theta in rec.joints}
    tools = ToolPoseBuffer(horizon_s=1e6)
    for stamp, msg in rec.tools:
        o, p = msg.pose.orientation, msg.pose.position
        tools.add(seconds(stamp), (p.x, p.y, p.z), (o.x, o.y, o.z, o.w))

    def tool_at(stamp):
        return tools.at(seconds(stamp))

    track = tracker.WindowTracker(config)
    t0 = bag_io.stamp_ns(frame_msg.header.stamp)
    assert track.start(pixels(frame_msg), best.u, best.v, seconds(t0), theta_at[t0], tool=tool_at(t0)).state \
        is tracker.TrackState.TRACKING
    mask = self_mask.SelfMask()
    processed = {s for _, s, _ in rec.features}  # the frames the original tracker saw
    offline = {}
    for _, stamp, img in rec.images:
        if stamp in processed:
            mask.update(pixels(img))
            result = track.update(pixels(img), seconds(stamp), theta_at[stamp], mask.mask, mask.scene_moving,
                                  tool_at(stamp))
            offline[stamp] = (result.u, result.v, result.state is tracker.TrackState.TRACKING)
    for _, stamp, m in rec.features:
        if m.state == FeaturePoint.STATE_TRACKING:
            assert offline[stamp] == (m.u, m.v, True)
    joints = JointAngleBuffer(horizon_s=1e6)
    for _, stamp, theta in rec.joints:
        joints.add(seconds(stamp), theta)
    collector = SweepCollector(joints)
    for recorded in rec.finals:
        runs = sweep_runs(rec, recorded)
        collector.start(seconds(runs[0][0] - EDGE_NS))
        for (_, end), (begin, _) in zip(runs, runs[1:]):
            collector.pause(0, seconds(end + EDGE_NS))
            collector.resume(0, seconds(begin - EDGE_NS))
        for stamp, (u, v, tracking) in offline.items():
            if runs[0][0] <= stamp <= runs[-1][1]:
                collector.add_feature(seconds(stamp), u, v, tracking)
        sweep = collector.stop(0, seconds(runs[-1][1] + EDGE_NS))
        theta, u, v = sweep.arrays()
        assert len(theta) == recorded.n_samples
        # Tracker + fit exactly: the offline (u, v) with the fitter's own theta.
        assert np.array_equal(u, recorded.sample_u) and np.array_equal(v, recorded.sample_v)
        exact = image_ellipse.fit(recorded.sample_theta, u, v)
        for name in COEFFICIENTS:
            assert getattr(exact, name) == pytest.approx(getattr(recorded, name), abs=OFFLINE_TOL_PX), name
        # The join with the bag's joint states: equal where the original fitter got them all.
        fit = image_ellipse.fit(theta, u, v)
        tol = 3.0 * recorded.center_sigma_px + OFFLINE_TOL_PX
        for name in COEFFICIENTS:
            assert getattr(fit, name) == pytest.approx(getattr(recorded, name), abs=tol), name


def stamp_msg(ns):
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(ns, 10**9)
    return msg


def test_live_replay_into_fresh_vision_nodes_gives_the_recorded_ellipses(launch, ros_node):
    rec = load()
    frame_msg, (u0, v0) = selection(rec)
    select_stamp = bag_io.stamp_ns(frame_msg.header.stamp)
    bag_ns_of_image = {s: t for t, s, _ in rec.images}

    def after_frame(stamp):  # bag time by which frame `stamp` and a joint state at/after it are out
        joint = min(t for t, s, _ in rec.joints if s >= stamp)
        return max(bag_ns_of_image[stamp], joint)

    # Events, in bag order: (pause after bag ns, what to do then).
    events = [(bag_ns_of_image[select_stamp], ('select', select_stamp))]
    for recorded in rec.finals:
        runs = sweep_runs(rec, recorded)
        for i, (first, last) in enumerate(runs):
            events.append((bag_ns_of_image[first] - 1, ('start' if i == 0 else 'resume', first - EDGE_NS)))
            events.append((after_frame(last), ('stop' if i == len(runs) - 1 else 'pause', last + EDGE_NS)))
    pause_at = [ns for ns, _ in events]
    assert pause_at == sorted(pause_at)

    vision_params = {'use_sim_time': True}
    track = launch('peg_align_vision', 'tracker_node', vision_params)
    fitter = launch('peg_align_vision', 'ellipse_fitter_node', vision_params)
    track.wait_for_output(vision_names.TRACKER_READY)
    fitter.wait_for_output(vision_names.ELLIPSE_FITTER_READY)
    features, ellipses, lost = [], [], []

    # Until the goal's result: the inserted peg then hides the hole, for longer than the tracker
    # waits (4 s) if the recording runs on that long after it.
    goal_over = max(s for t, s, _ in rec.features if t <= rec.result_ns)

    def on_feature(m):
        features.append(bag_io.stamp_ns(m.header.stamp))
        if m.state == FeaturePoint.STATE_LOST and features[-1] <= goal_over:
            lost.append(m.message)

    ros_node.create_subscription(FeaturePoint, vision_names.FEATURE_TOPIC, on_feature, 1000)
    ros_node.create_subscription(ImageEllipse, vision_names.ELLIPSE_TOPIC,
                                 lambda m: ellipses.append(m) if m.final else None, 10)
    clock = ros_node.create_publisher(Clock, sim_names.CLOCK_TOPIC, 10)
    # (both vision nodes run on sim time: the clock's acknowledgement below needs them matched)
    assert spin_until(ros_node, lambda: clock.get_subscription_count() >= 2, timeout=30), \
        clock.get_subscription_count()
    detect = ros_node.create_client(DetectFeatures, vision_names.DETECT_SERVICE)
    select = ros_node.create_client(SelectFeature, vision_names.SELECT_SERVICE)
    sweep = ros_node.create_client(SweepControl, vision_names.SWEEP_SERVICE)
    assert detect.wait_for_service(10) and sweep.wait_for_service(10)

    # Only the part of the bag the events need (the approach before the select and the
    # insertion after the last sweep take time at half speed and check nothing here).
    with bag_io.BagReader(BAG) as reader:
        start_offset_s = max(0, pause_at[0] - WINDOW_MARGIN_NS - reader.start_ns) * 1e-9
    play = launch('peg_align_bag_tools', 'bag_play', args=[
        str(BAG), '--topics', sim_names.IMAGE_TOPIC, sim_names.JOINT_STATES_TOPIC, sim_names.CLOCK_TOPIC,
        '--rate', str(REPLAY_RATE), '--pause-at', *map(str, pause_at),
        '--start-offset', f'{start_offset_s:.9f}',
        '--playback-until-nsec', str(pause_at[-1] + WINDOW_MARGIN_NS)])
    commands = {'start': SweepControl.Request.START, 'pause': SweepControl.Request.PAUSE,
                'resume': SweepControl.Request.RESUME, 'stop': SweepControl.Request.STOP}
    resume = ros_node.create_client(Trigger, '/bag_play/resume')
    assert resume.wait_for_service(30)
    for n, (_, (what, stamp)) in enumerate(events, start=1):
        assert spin_until(ros_node, lambda n=n: f'({n}/{len(events)})' in play.output(), timeout=120), \
            play.output()
        if what == 'select':
            def latest_is_select_frame(stamp=stamp):
                answer = call_service(ros_node, detect, DetectFeatures.Request())
                return answer.candidates and bag_io.stamp_ns(answer.candidates[0].header.stamp) == stamp
            assert spin_until(ros_node, latest_is_select_frame, timeout=10)
            answer = call_service(ros_node, select, SelectFeature.Request(u=u0, v=v0))
            assert answer.success, answer.message
        else:
            if what in ('pause', 'stop'):  # the run's last frame has been tracked and delivered
                spin_until(ros_node, lambda s=stamp - EDGE_NS: s in features, timeout=5)
            clock.publish(stamp_msg(stamp))
            # The fitter has the clock before the command (which it stamps with it): received
            # by every subscriber (reliable: acknowledged) before the command goes out.
            assert clock.wait_for_all_acked(Duration(seconds=20)), 'the clock was not acknowledged'
            # Not resent: a second START would skip a sweep id, a second resume (below) a pause.
            answer = call_service(ros_node, sweep, SweepControl.Request(command=commands[what]), timeout=10,
                                  resend=False)
            assert answer.success, answer.message
        call_service(ros_node, resume, Trigger.Request(), resend=False)
    assert spin_until(ros_node, lambda: 'bag_play done' in play.output(), timeout=120), play.output()
    spin_until(ros_node, lambda: len(ellipses) >= len(rec.finals), timeout=5)

    assert not lost, lost[:1]  # frames may drop under load; the track may not
    assert [e.sweep_id for e in ellipses] == list(range(1, len(rec.finals) + 1))
    for got, recorded in zip(ellipses, rec.finals):
        assert got.valid, got.message
        assert (1 - MAX_LOST_FRACTION) * recorded.n_samples <= got.n_samples <= recorded.n_samples, \
            (got.n_samples, got.n_dropped, fitter.output()[-2000:])
        # The recorded samples the live sweep also got (a frame lost on the best-effort camera
        # topic removes its sample): the live fit must be their fit.
        recorded_samples = {t: (u, v) for t, u, v in zip(recorded.sample_theta, recorded.sample_u,
                                                         recorded.sample_v)}
        live = list(zip(got.sample_theta, got.sample_u, got.sample_v))
        strays = [(t, u, v, recorded_samples.get(t)) for t, u, v in live
                  if not np.allclose(recorded_samples.get(t, (np.inf, np.inf)), (u, v), rtol=0, atol=1e-9)]
        assert not strays, (got.sweep_id, len(strays), strays[:3])
        expected = image_ellipse.fit(*np.array(live).T)
        for name in COEFFICIENTS:
            assert getattr(got, name) == pytest.approx(getattr(expected, name), abs=OFFLINE_TOL_PX), \
                (name, got.sweep_id, got.n_samples, recorded.n_samples)
