"""The person-tracker service over real Zenoh sessions, fed with a recorded stream."""
from __future__ import annotations

import signal
import threading
import time

import cv2
import numpy as np
import pytest
import zenoh

from middleware import keys
from middleware.config import ConfigError, ZenohSettings
from middleware.schemas import Event, Frame, LockstepAck, Track2D, TrackerCommand, decode, encode
from middleware.service import Service, ServiceConfig
from services.person_tracker.service import Params, TrackerApp
from services.person_tracker.sources import make_source, source_types
from tests.conftest import PYTHON, REPO, wait_for
from tests.test_person_tracker_recorded import Clip, recorded_clip  # noqa: F401 - session fixture

pytestmark = pytest.mark.integration
NAME = "tracker_cam1"


def frame_of(clip: Clip, k: int, *, seq: int | None = None, image: np.ndarray | None = None,
             pixel_format: str = "rgb8") -> Frame:
    img = clip.image(k) if image is None else image
    row = clip.rows[k]
    cam = row["cameras"][clip.camera]
    h, w = img.shape[:2]
    return Frame(camera=clip.camera, seq=k if seq is None else seq, sim_time=row["sim_time"],
                 wall_time=1000.0 + k, width=w, height=h, pixel_format=pixel_format, fx=cam["fx"],
                 fy=cam["fy"], cx=cam["cx"], cy=cam["cy"], renderer="test", pixels=img.tobytes())


class Inbox:
    """Everything a test session receives on the tracker's keys, decoded."""

    def __init__(self, session, consumer: str = NAME) -> None:
        self.tracks: list[Track2D] = []
        self.events: list[Event] = []
        self.acks: list[int] = []
        self.lock = threading.Lock()
        self.subs = [
            session.declare_subscriber(keys.track2d("cam1"), lambda s: self._add(self.tracks, decode(Track2D, s.payload.to_bytes()))),
            session.declare_subscriber(keys.event(consumer), lambda s: self._add(self.events, decode(Event, s.payload.to_bytes()))),
            session.declare_subscriber(keys.lockstep_ack(consumer),
                                       lambda s: self._add(self.acks, decode(LockstepAck, s.payload.to_bytes()).seq)),
        ]

    def _add(self, where, item) -> None:
        with self.lock:
            where.append(item)

    def events_of(self, kind: str) -> list[Event]:
        with self.lock:
            return [e for e in self.events if e.kind == kind]


@pytest.fixture
def tracker_app(router, client_factory, studio_cfg):
    """A TrackerApp in lockstep on its own client session (a Service with no signal handlers)."""
    apps = []

    def make(**params):
        cfg = ServiceConfig(name=NAME, kind="person_tracker", studio=studio_cfg,
                            zenoh=ZenohSettings(mode="client", connect=[router]),
                            params={"camera": "cam1", "lockstep": True, **params})
        svc = Service(cfg, session=client_factory(), install_signals=False)
        app = TrackerApp(svc, Params(**cfg.params))
        app.start()
        apps.append((svc, app))
        return svc, app

    yield make
    for svc, app in apps:
        app.close()
        svc.close()


def routed(test_session, svc: Service, *extra_keys: str, timeout: float = 20.0) -> None:
    """Wait until every key the test and the service exchange reaches a subscriber on the other
    side (a fixed sleep is not enough on a loaded machine: a frame sent too early is lost)."""
    probes = [test_session.declare_publisher(k)
              for k in (keys.frame("cam1"), keys.tracker_command("cam1"), *extra_keys)]
    probes += [svc.session.declare_publisher(k)
               for k in (keys.track2d("cam1"), keys.event(NAME), keys.lockstep_ack(NAME))]
    ok = wait_for(lambda: all(p.matching_status.matching for p in probes), timeout)
    for p in probes:
        p.undeclare()
    assert ok, "the subscriptions did not reach the router"


def track_of(inbox: Inbox, seq: int, timeout: float = 5.0) -> Track2D:
    """The track of frame ``seq``: the ack and the track come on different keys, so the track
    may arrive after the ack that ``step`` waits for."""
    assert wait_for(lambda: any(t.frame_seq == seq for t in inbox.tracks), timeout), f"no track for frame {seq}"
    with inbox.lock:
        return next(t for t in reversed(inbox.tracks) if t.frame_seq == seq)


def step(pub_session, inbox: Inbox, frame: Frame, timeout: float = 10.0) -> None:
    """Publish one frame and wait, as the lockstep clock does, for its acknowledgement."""
    n = len(inbox.acks)
    # blocking congestion control: by default Zenoh drops a message (here a 0.9 MB frame, many
    # fragments) when the transmit queue is full, which a loaded machine makes happen
    pub_session.put(keys.frame("cam1"), encode(frame), congestion_control=zenoh.CongestionControl.BLOCK)
    assert wait_for(lambda: len(inbox.acks) > n, timeout), f"no ack for frame {frame.seq}"


def test_service_tracks_a_recorded_stream_in_lockstep(tracker_app, client_factory, recorded_clip):
    clip = recorded_clip
    test = client_factory()
    inbox = Inbox(test)
    alive = []
    live_sub = test.liveliness().declare_subscriber(keys.lockstep_consumer(NAME), lambda s: alive.append(s.kind),
                                                    history=True)
    svc, app = tracker_app()
    assert wait_for(lambda: alive, 5.0), "no lockstep liveliness token"
    routed(test, svc)
    x, y, h, th = clip.truth(0)
    test.put(keys.tracker_command("cam1"), encode(TrackerCommand(camera="cam1", action="init", x=x, y=y, h=h, theta=th)))
    time.sleep(0.2)
    n = min(len(clip), 10)
    for k in range(n):
        step(test, inbox, frame_of(clip, k))
    assert wait_for(lambda: len(inbox.tracks) >= n, 5.0)
    tracks = {t.frame_seq: t for t in inbox.tracks}
    assert sorted(tracks) == list(range(n))  # one track per frame, with that frame's seq
    assert inbox.acks == list(range(n))      # each frame acknowledged once, in order
    for k in range(1, n):
        t = tracks[k]
        assert t.sim_time == clip.rows[k]["sim_time"] and t.wall_time == 1000.0 + k
        assert t.status == "tracking" and t.camera == "cam1"
        truth = clip.truth(k)
        assert np.hypot(t.x - truth[0], t.y - truth[1]) < 0.05 * truth[2]
        assert abs(t.h / truth[2] - 1) < 0.05
        assert 0.5 < t.likelihood < 1.0 and len(t.covariance) == 16 and t.iterations > 0
    # the head-identity score (identity.py) goes out with the track: her head, frame after frame
    assert tracks[0].identity is None and all(tracks[k].identity > 0.9 for k in range(2, n))
    assert inbox.events_of("reinit"), "the init command produced no event"
    live_sub.undeclare()


def test_bad_frames_produce_events_and_the_service_keeps_tracking(tracker_app, client_factory, recorded_clip):
    clip = recorded_clip
    test = client_factory()
    inbox = Inbox(test)
    svc, app = tracker_app(init_pose=[float(v) for v in clip.truth(0)])
    routed(test, svc)
    step(test, inbox, frame_of(clip, 0))
    small = cv2.resize(clip.image(1), (320, 240))
    step(test, inbox, frame_of(clip, 1, image=small))
    gray = cv2.cvtColor(clip.image(2), cv2.COLOR_RGB2GRAY)
    step(test, inbox, frame_of(clip, 2, image=gray, pixel_format="gray8"))
    test.put(keys.frame("cam1"), b"not a frame")  # undecodable: counted and dropped by the Service
    step(test, inbox, frame_of(clip, 3))
    assert wait_for(lambda: len(inbox.events_of("bad_frame")) >= 2, 3.0)
    reasons = [e.reason for e in inbox.events_of("bad_frame")]
    assert any("320x240" in r and "640x480" in r for r in reasons), reasons
    assert any("gray8" in r for r in reasons), reasons
    assert wait_for(lambda: {t.frame_seq for t in inbox.tracks} >= {0, 3}, 3.0)
    assert {t.frame_seq for t in inbox.tracks} == {0, 3}  # no track for the rejected frames
    assert svc.counters["bad_frames"] == 2 and svc.counters["bad_messages"] == 1
    assert [t for t in inbox.tracks if t.frame_seq == 3][0].status == "tracking"


def test_commands_stop_start_redetect_and_refuse_a_bad_init(tracker_app, client_factory, recorded_clip):
    clip = recorded_clip
    test = client_factory()
    inbox = Inbox(test)
    svc, app = tracker_app(auto_redetect=False)
    routed(test, svc)

    def cmd(**kw):
        test.put(keys.tracker_command("cam1"), encode(TrackerCommand(camera="cam1", **kw)))
        time.sleep(0.2)

    step(test, inbox, frame_of(clip, 0))
    assert track_of(inbox, 0).status == "initializing"
    cmd(action="redetect")  # the presenter faces cam1 at the start of greenwall_walk
    step(test, inbox, frame_of(clip, 1))
    assert wait_for(lambda: inbox.events_of("reinit"), 3.0)
    assert "face" in inbox.events_of("reinit")[-1].reason
    t = track_of(inbox, 1)
    truth = clip.truth(1)
    assert t.status == "tracking"
    assert np.hypot(t.x - truth[0], t.y - truth[1]) < 0.1 * truth[2] and abs(t.h / truth[2] - 1) < 0.1
    cmd(action="stop")
    step(test, inbox, frame_of(clip, 2))
    assert track_of(inbox, 2).status == "stopped"
    cmd(action="start")
    step(test, inbox, frame_of(clip, 3))
    assert track_of(inbox, 3).status == "tracking"
    cmd(action="init", x=100.0, y=100.0)  # no h
    step(test, inbox, frame_of(clip, 4))
    assert wait_for(lambda: inbox.events_of("bad_command"), 3.0)
    assert "h" in inbox.events_of("bad_command")[-1].reason
    test.put(keys.tracker_command("cam1"), encode(TrackerCommand(camera="cam2", action="stop")))
    time.sleep(0.2)
    step(test, inbox, frame_of(clip, 5))
    assert track_of(inbox, 5).status == "tracking"  # another camera's command is not ours
    assert svc.counters["commands_wrong_camera"] == 1


def test_a_redetect_command_detects_on_every_nth_frame_until_it_gives_up(tracker_app, client_factory, recorded_clip):
    """No face on a plain grey frame: the command runs the detector on its first frame and then on
    every redetect_every-th of its redetect_frames, then says it failed."""
    clip = recorded_clip
    test = client_factory()
    inbox = Inbox(test)
    svc, app = tracker_app(auto_redetect=False, redetect_frames=7, redetect_every=3)
    routed(test, svc)
    test.put(keys.tracker_command("cam1"), encode(TrackerCommand(camera="cam1", action="redetect")))
    time.sleep(0.2)
    grey = np.full_like(clip.image(0), 128)
    for k in range(9):
        step(test, inbox, frame_of(clip, k, image=grey))
    assert wait_for(lambda: inbox.events_of("redetect_failed"), 3.0)
    assert svc.counters["face_detections"] == 3  # frames 0, 3 and 6 of the command's 7
    assert len(inbox.events_of("redetect_failed")) == 1


def test_frame_sources_are_registered_by_type_and_checked(tracker_app):
    assert {"zenoh", "opencv"} <= set(source_types())
    with pytest.raises(ConfigError, match=r"source\.type.*unknown frame source 'firewire'"):
        make_source({"type": "firewire"}, "cam1")
    with pytest.raises(ConfigError, match=r"uri"):
        make_source({"type": "opencv"}, "cam1")
    with pytest.raises(ConfigError, match="cannot open"):
        make_source({"type": "opencv", "uri": "/nonexistent/clip.mp4"}, "cam1").start(lambda f: None)


def test_opencv_source_plays_a_recorded_image_sequence(recorded_clip):
    """cv2.VideoCapture reads the recording's PNG sequence as a stream of bgr8 frames."""
    clip = recorded_clip
    src = make_source({"type": "opencv", "uri": str(clip.folder / clip.camera / "%06d.png"),
                       "realtime": False, "hfov_deg": 26.0, "max_frames": 5}, "cam1")
    got: list[Frame] = []
    src.start(got.append)
    assert wait_for(lambda: src.finished, 10.0)
    src.stop()
    assert [f.seq for f in got] == list(range(5))
    assert got[0].pixel_format == "bgr8" and (got[0].width, got[0].height) == (640, 480)
    np.testing.assert_array_equal(got[2].image()[:, :, ::-1], clip.image(2))
    assert got[0].fx == pytest.approx((640 / 2) / np.tan(np.radians(13.0)))


@pytest.mark.system
def test_service_process_on_an_opencv_source_publishes_tracks_and_stops_on_sigint(
        router, client_factory, processes, recorded_clip, tmp_path):
    """The real process (python -m services.person_tracker) tracking a recorded clip via OpenCV."""
    clip = recorded_clip
    test = client_factory()
    inbox = Inbox(test)
    x, y, h, th = (float(v) for v in clip.truth(0))
    uri = str(clip.folder / clip.camera / "%06d.png")
    proc = processes.start([
        PYTHON, "-m", "services.person_tracker", "--name", NAME, "--config", str(REPO / "deploy" / "studio.yaml"),
        "--connect", router, "--param", f"source={{type: opencv, uri: '{uri}', fps: 25, loop: true}}",
        "--param", f"init_pose=[{x}, {y}, {h}, {th}]", "--param", "lockstep=false"])
    assert wait_for(lambda: len(inbox.tracks) >= 8, 30.0), proc.stdout.read1().decode() if proc.poll() else "no tracks"
    seqs = [t.frame_seq for t in inbox.tracks]
    assert seqs == sorted(seqs)
    assert all(t.status == "tracking" for t in inbox.tracks[:5])
    proc.send_signal(signal.SIGINT)
    assert proc.wait(15) == 0


@pytest.mark.parametrize("ego_motion", [True, False])
def test_service_follows_a_fast_pan_with_the_robots_camera_pose(tracker_app, client_factory, ego_motion):
    """RobotState (the robot's camera_optical pose) goes into the prediction; without it the
    contour is left behind by a 39 px/frame pan."""
    from middleware.schemas import RobotState
    from tests.test_person_tracker_ccd import synthetic_frame
    from tests.test_person_tracker_tracker import _panned

    test = client_factory()
    inbox = Inbox(test)
    svc, app = tracker_app(ego_motion=ego_motion)
    assert app.robot == ("rx160l" if ego_motion else None)
    routed(test, svc, *([keys.robot_state("rx160l")] if ego_motion else []))
    angles = [np.radians(14.0) * np.sin(k / 5) for k in range(25)]
    _, pose0 = _panned(angles[0])
    test.put(keys.tracker_command("cam1"), encode(TrackerCommand(camera="cam1", action="init", x=pose0[0],
                                                                 y=pose0[1], h=pose0[2], theta=pose0[3])))
    time.sleep(0.2)
    truths = {}
    for k, a in enumerate(angles):
        t = k / 25
        view, truth = _panned(a)
        truths[k] = truth
        test.put(keys.robot_state("rx160l"), encode(RobotState(
            robot="rx160l", seq=k, sim_time=t, wall_time=1000.0 + t, q=[0.0] * 6, qd=[0.0] * 6,
            flange_pose=[0.0] * 6 + [1.0], camera_pose=[0.0, 0.0, 0.0, 0.0, np.sin(a / 2), 0.0, np.cos(a / 2)],
            zoom_hfov_deg=43.6, focus_m=3.0)))
        if ego_motion:
            assert wait_for(lambda: app.camera_rotation(t) is not None, 5.0), f"no RobotState for frame {k}"
        img = synthetic_frame(truth, clutter=True, seed=k % 4)
        step(test, inbox, Frame(camera="cam1", seq=k, sim_time=t, wall_time=1000.0 + t, width=640, height=480,
                                pixel_format="rgb8", fx=view.fx, fy=view.fy, cx=view.cx, cy=view.cy,
                                renderer="test", pixels=img.tobytes()))
    assert wait_for(lambda: len(inbox.tracks) >= len(angles), 5.0)
    err = np.array([np.hypot(tr.x - truths[tr.frame_seq][0], tr.y - truths[tr.frame_seq][1]) for tr in inbox.tracks])
    if ego_motion:
        assert err.max() < 2.0 and svc.counters["robot_states_missing"] == 0
    else:
        assert err.mean() > 20.0


@pytest.mark.parametrize("stamped", [True, False])
def test_an_init_projected_before_a_pan_is_carried_to_the_frame_it_is_applied_to(tracker_app, stamped):
    """The handover projects its init with the camera pose of its newest robot state; by the frame
    the tracker applies it to, a camera turning at 30°/s has moved 0.2 s on (84 px here). Stamped
    with the projection's time, the init is carried through that turn (the robot's states) and the
    first fit lands on her; unstamped, it starts a whole h off and does not."""
    from middleware.schemas import RobotState
    from tests.test_person_tracker_ccd import synthetic_frame
    from tests.test_person_tracker_tracker import _panned

    _, app = tracker_app(ego_motion=True, lockstep=False)
    rate = np.radians(30.0)
    for k in range(21):  # robot states every 10 ms, the camera panning at `rate`
        a = rate * 0.01 * k
        app._on_state(RobotState(robot="rx160l", seq=k, sim_time=0.01 * k, wall_time=0.0, q=[0.0] * 6, qd=[0.0] * 6,
                                 flange_pose=[0.0] * 6 + [1.0],
                                 camera_pose=[0.0, 0.0, 0.0, 0.0, np.sin(a / 2), 0.0, np.cos(a / 2)],
                                 zoom_hfov_deg=43.6, focus_m=3.0), "")
    _, pose0 = _panned(0.0)  # the projection, at t = 0
    app._on_command(TrackerCommand(camera="cam1", action="init", x=pose0[0], y=pose0[1], h=pose0[2],
                                   theta=pose0[3], sim_time=0.0 if stamped else None), "")
    view, truth = _panned(rate * 0.2)  # the frame it is applied to, 0.2 s on
    assert np.hypot(*(truth[:2] - pose0[:2])) > 0.8 * truth[2]
    img = synthetic_frame(truth, clutter=True, seed=1)
    track = app.process(Frame(camera="cam1", seq=1, sim_time=0.2, wall_time=0.0, width=640, height=480,
                              pixel_format="rgb8", fx=view.fx, fy=view.fy, cx=view.cx, cy=view.cy,
                              renderer="test", pixels=img.tobytes()))
    err = np.hypot(track.x - truth[0], track.y - truth[1])
    if stamped:
        assert err < 0.05 * truth[2]
    else:
        assert err > 0.3 * truth[2]


def test_a_bad_init_turn_names_its_key():
    from middleware.config import validate
    from services.person_tracker.service import Params

    with pytest.raises(ConfigError, match=r"services\[tracker_cam1\]\.params: init_turns\[1\]"):
        validate(Params, {"camera": "cam1", "init_turns": [0.0, 1.5]}, "services[tracker_cam1].params")


def test_the_disparity_cue_reads_the_overhead_estimate_through_the_robots_camera(tracker_app, studio_cfg):
    """method voting: the service subscribes to the overhead's Track3D and the robot's camera pose;
    each frame's disparity input is the newest estimate from before the frame, seen from the pose
    nearest the frame with the frame's zoom, projected with the studio's configured presenter
    height — and it reaches the fused tracker."""
    from middleware.schemas import RobotState, Track3D
    from services.handover.projection import project_presenter
    from services.person_tracker.cues import DisparityCue

    _, app = tracker_app(method="voting", lockstep=False)
    assert app.uses_overhead and app.robot == "rx160l"
    W, H, fx = 640, 480, 700.0
    # the camera 4 m in front of the set centre at 1.6 m, looking at it (optical x right = world x,
    # y down = −z, z forward = +y): a rotation of −90° about x
    pose = [0.0, -4.0, 1.6, -np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]
    for k in range(6):  # robot states every 20 ms
        app._on_state(RobotState(robot="rx160l", seq=k, sim_time=0.02 * k, wall_time=0.0, q=[0.0] * 6, qd=[0.0] * 6,
                                 flange_pose=[0.0] * 6 + [1.0], camera_pose=pose, zoom_hfov_deg=50.0, focus_m=4.0), "")
    est = dict(x=0.3, y=0.0, z=0.0, spread=[0.03, 0.04, 0.0], likelihood=0.9, status="tracking")
    app._on_track3d(Track3D(frame_seq=1, sim_time=0.04, wall_time=0.0, **est), "")
    app._on_track3d(Track3D(frame_seq=2, sim_time=0.08, wall_time=0.0, **est | {"x": 9.0}), "")  # the frame's own: not yet
    app._on_track3d(Track3D(frame_seq=3, sim_time=0.05, wall_time=0.0, x=float("nan"), y=0.0, z=0.0,
                            spread=[0.1] * 3, likelihood=0.5, status="tracking"), "")
    assert app.svc.counters["track3d_bad"] == 1
    frame = Frame(camera="cam1", seq=2, sim_time=0.08, wall_time=0.0, width=W, height=H, pixel_format="rgb8",
                  fx=fx, fy=fx, cx=W / 2, cy=H / 2, renderer="test", pixels=bytes(W * H * 3))
    ov = app.overhead_context(frame)["overhead"]
    assert ov.position == (0.3, 0.0, 0.0) and ov.age_s == pytest.approx(0.04) and ov.spread_m == pytest.approx(0.05)
    assert ov.hfov_deg == pytest.approx(np.degrees(2 * np.arctan(W / 2 / fx)))
    assert ov.world_T_optical[:3, 2] == pytest.approx([0.0, 1.0, 0.0])  # looking along +y
    cue = next(c for c in app.tracker.cues.cues if isinstance(c, DisparityCue))
    assert cue.height_m == studio_cfg.presenter.height_m
    got = cue.project(ov, W, H)
    want = project_presenter(ov.world_T_optical, ov.hfov_deg, W, H, ov.position, studio_cfg.presenter.height_m)
    assert got is not None and (got.x, got.y, got.h) == pytest.approx((want.x, want.y, want.h))
    assert got.x > W / 2  # she stands 0.3 m to the camera's right
    # and process() hands it to the fused tracker
    seen = []
    step = app.tracker.step
    app.tracker.step = lambda image, t, view=None, context=None: (seen.append(context), step(image, t, view, context))[1]
    app.process(frame)
    assert seen and seen[0]["overhead"].position == (0.3, 0.0, 0.0)


@pytest.mark.parametrize("gate", [True, False])
def test_a_head_change_with_nobody_like_her_near_is_not_a_swap(tracker_app, gate):
    """The overhead says nobody in her colours is near her: her head's sudden change (a look the
    template has not seen) keeps her tracked with the gate, and is a swap (lost) without it."""
    from middleware.schemas import Track3D
    from tests.test_person_tracker_identity import POSE, face_frame

    _, app = tracker_app(lockstep=False, init_pose=[float(v) for v in POSE], lookalike_gate=gate)
    assert app.lookalike_gate is gate
    statuses = []
    for k in range(14):
        t = k / 25.0
        app._on_track3d(Track3D(frame_seq=k, sim_time=t - 0.02, wall_time=0.0, x=0.0, y=0.5, z=0.0,
                                spread=[0.03, 0.03, 0.0], likelihood=0.9, status="tracking",
                                others=[[3.5, 0.5]]), "")  # someone like her, but 3.5 m away
        img = face_frame(seed=k) if k < 12 else face_frame(mirrored=1.0, seed=k)
        frame = Frame(camera="cam1", seq=k, sim_time=t, wall_time=0.0, width=640, height=480, pixel_format="rgb8",
                      fx=700.0, fy=700.0, cx=320.0, cy=240.0, renderer="test", pixels=img.tobytes())
        statuses.append(app.process(frame).status)
    assert statuses[:12] == ["tracking"] * 12
    assert statuses[12:] == (["tracking"] * 2 if gate else ["lost"] * 2)
    assert (app.svc.gauges["identity_falls_waived"] >= 1) is gate
