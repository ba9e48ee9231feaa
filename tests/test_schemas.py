"""Schema round trips and malformed inputs: decoding never crashes, it raises MessageError."""
from __future__ import annotations

import msgspec
import pytest
from hypothesis import given, settings, strategies as st

from middleware import schemas
from middleware.schemas import Frame, MessageError, SchemaVersionError, decode, encode

CONTROL_TYPES = [getattr(schemas, n) for n in schemas.__all__
                 if isinstance(getattr(schemas, n), type) and issubclass(getattr(schemas, n), schemas._Msg)]

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


def _frame(w=64, h=48, fmt="rgb8", seq=7):
    ch = 1 if fmt == "gray8" else 3
    return Frame(camera="cam1", seq=seq, sim_time=1.25, wall_time=1.7e9, width=w, height=h, pixel_format=fmt,
                 fx=500.0, fy=500.0, cx=w / 2, cy=h / 2, renderer="egl", pixels=bytes(range(256)) * (w * h * ch // 256)
                 + bytes(w * h * ch % 256))


@pytest.mark.parametrize("fmt", ["rgb8", "bgr8", "gray8"])
def test_frame_round_trip_is_binary_header_plus_raw_pixels(fmt):
    f = _frame(fmt=fmt)
    data = encode(f)
    assert data[:4] == b"SFRM"
    assert data.endswith(bytes(f.pixels))
    assert len(data) - len(f.pixels) < 128  # header is small, no base64/JSON of pixels
    g = decode(Frame, data)
    assert (g.camera, g.seq, g.width, g.height, g.pixel_format, g.renderer) == ("cam1", 7, 64, 48, fmt, "egl")
    assert bytes(g.pixels) == bytes(f.pixels)
    assert g.image().shape[:2] == (48, 64)


def test_frame_640x480_size():
    f = Frame(camera="c", seq=0, sim_time=0, wall_time=0, width=640, height=480, fx=1, fy=1, cx=0, cy=0,
              pixels=bytes(640 * 480 * 3))
    assert len(encode(f)) < 640 * 480 * 3 + 128


def test_frame_wrong_pixel_count_is_refused():
    data = encode(_frame())
    with pytest.raises(MessageError, match="pixel bytes"):
        decode(Frame, data[:-1])


def test_frame_wrong_version_is_a_typed_error():
    data = bytearray(encode(_frame()))
    data[4] = 99
    with pytest.raises(SchemaVersionError):
        decode(Frame, bytes(data))


@given(st.binary(max_size=2048))
@settings(max_examples=3000, deadline=None)
def test_frame_decoder_never_crashes_on_garbage(data):
    try:
        decode(Frame, data)
    except MessageError:
        pass


@given(st.binary(max_size=512))
@settings(max_examples=1500, deadline=None)
def test_control_decoders_never_crash_on_garbage(data):
    for cls in CONTROL_TYPES:
        try:
            decode(cls, data)
        except MessageError:
            pass


track2d = st.builds(
    schemas.Track2D, camera=st.text(min_size=1, max_size=12), frame_seq=st.integers(0, 2**53),
    sim_time=finite, wall_time=finite, x=finite, y=finite, h=finite, theta=finite,
    covariance=st.lists(finite, min_size=16, max_size=16), likelihood=finite,
    status=st.sampled_from(["tracking", "lost", "initializing", "stopped"]))


@given(track2d)
@settings(max_examples=1000, deadline=None)
def test_track2d_round_trip(msg):
    assert decode(schemas.Track2D, encode(msg)) == msg


def test_nan_is_not_silently_accepted():
    """JSON has no NaN: msgspec writes null, which the receiver refuses (counted and dropped)."""
    t = schemas.Track3D(frame_seq=1, sim_time=0, wall_time=0, x=float("nan"), y=0, z=0, spread=[0, 0, 0],
                        likelihood=0.1, status="tracking")
    with pytest.raises(MessageError):
        decode(schemas.Track3D, encode(t))


@pytest.mark.parametrize("cls", CONTROL_TYPES, ids=lambda c: c.__name__)
def test_every_control_message_rejects_other_types_and_versions(cls):
    other = schemas.LockstepAck(consumer="x", seq=1) if cls is not schemas.LockstepAck else \
        schemas.SimControl(action="pause")
    with pytest.raises(MessageError):
        decode(cls, encode(other))
    wrong = msgspec.json.encode({"t": cls.__name__, "v": 99})
    with pytest.raises(MessageError):
        decode(cls, wrong)


def test_track2d_fields():
    t = schemas.Track2D(camera="cam1", frame_seq=3, sim_time=0.12, wall_time=1.0, x=320, y=200, h=80, theta=0.01,
                        covariance=[0.0] * 16, likelihood=0.7, status="tracking")
    assert decode(schemas.Track2D, encode(t)) == t
    with pytest.raises(MessageError, match="status"):
        decode(schemas.Track2D, encode(t).replace(b'"tracking"', b'"dancing"'))


def test_event_data_that_is_not_scalar_goes_on_the_bus_as_json_text():
    """A service's Event evidence may hold points and lists (the handover's ``others``, a track's
    x, y, h); the bus carries them as JSON text, so every consumer decodes the event."""
    import json

    from middleware.service import event_data

    data = event_data({"identity": 0.85, "overhead": [0.9, 0.2], "others": [[0.3, -0.2]], "none": None, "ok": True})
    ev = schemas.Event(source="handover", kind="hold", reason="r", wall_time=0.0, data=data)
    got = schemas.decode(schemas.Event, schemas.encode(ev)).data
    assert got["identity"] == 0.85 and got["none"] is None and got["ok"] is True
    assert json.loads(got["overhead"]) == [0.9, 0.2] and json.loads(got["others"]) == [[0.3, -0.2]]
