"""Frame sources of the person tracker, registered by type string (STYLE.md §5).

A source delivers :class:`middleware.schemas.Frame` objects to a callback until stopped:

* ``zenoh``  — the camera stream on ``keys.frame(camera)`` (the simulator's TV cameras, or any
  publisher of Frames); undecodable payloads are counted and dropped by the Service.
* ``opencv`` — anything ``cv2.VideoCapture`` opens: a video file, a device index ("0"), an RTSP or
  HTTP URL. Frames are bgr8 with the stream's own time stamps (CAP_PROP_POS_MSEC, else
  seq / fps) and pinhole intrinsics from a horizontal field of view (``hfov_deg``).

New kinds subclass :class:`FrameSource`, give a pydantic ``Params`` model and register with
``@register_source("name")``. The service picks one by ``params.source.type``.
"""
from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from typing import Any, Callable, ClassVar

from pydantic import BaseModel, ConfigDict, Field

from middleware import keys
from middleware.config import ConfigError, hfov_to_fx, validate
from middleware.schemas import Frame

__all__ = ["FrameSource", "register_source", "make_source", "source_types",
           "ZenohFrameSource", "OpenCVFrameSource"]

FrameCallback = Callable[[Frame], None]
_REGISTRY: dict[str, type["FrameSource"]] = {}


class _Params(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class FrameSource(ABC):
    """Base class: ``start(on_frame)`` begins delivering frames, ``stop()`` ends it (idempotent)."""

    type_name: ClassVar[str] = ""
    Params: ClassVar[type[BaseModel]] = _Params

    def __init__(self, camera: str, params: BaseModel, service: Any = None) -> None:
        self.camera = camera
        self.params = params
        self.service = service

    @abstractmethod
    def start(self, on_frame: FrameCallback) -> None: ...

    @abstractmethod
    def stop(self) -> None: ...

    @property
    def finished(self) -> bool:
        """True once a finite source (a file without looping) has delivered its last frame."""
        return False


def register_source(name: str):
    """Class decorator: make a FrameSource subclass available as ``source.type: name``."""

    def deco(cls: type[FrameSource]) -> type[FrameSource]:
        if name in _REGISTRY and _REGISTRY[name] is not cls:
            raise ValueError(f"frame source type {name!r} is already registered by {_REGISTRY[name].__name__}")
        cls.type_name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def source_types() -> list[str]:
    return sorted(_REGISTRY)


def make_source(spec: dict[str, Any], camera: str, service: Any = None, where: str = "source") -> FrameSource:
    """Build the source described by ``spec`` = {type: NAME, …its params}; ConfigError names the key."""
    if not isinstance(spec, dict):
        raise ConfigError(f"invalid config {where}: expected a mapping with a 'type', got {spec!r}")
    kind = spec.get("type", "zenoh")
    cls = _REGISTRY.get(kind)
    if cls is None:
        raise ConfigError(f"invalid config {where}.type: unknown frame source {kind!r}; "
                          f"registered: {source_types()}")
    args = {k: v for k, v in spec.items() if k != "type"}
    return cls(camera, validate(cls.Params, args, where), service)


# --------------------------------------------------------------------------- zenoh
class _ZenohParams(_Params):
    key_camera: str | None = None  # subscribe to another camera's stream than the tracked one


@register_source("zenoh")
class ZenohFrameSource(FrameSource):
    """Frames published on ``keys.frame(camera)`` (the simulator's robot TV cameras)."""

    Params = _ZenohParams

    def __init__(self, camera: str, params: _ZenohParams, service: Any = None) -> None:
        super().__init__(camera, params, service)
        if service is None:
            raise ValueError("the zenoh frame source needs the Service whose session it subscribes with")
        self._sub = None

    def start(self, on_frame: FrameCallback) -> None:
        key = keys.frame(self.params.key_camera or self.camera)
        self._sub = self.service.subscribe(key, Frame, lambda msg, _key: on_frame(msg))

    def stop(self) -> None:
        sub, self._sub = self._sub, None
        if sub is not None and hasattr(sub, "undeclare"):
            try:
                sub.undeclare()
            except Exception:  # the session may already be closed at shutdown
                pass


# --------------------------------------------------------------------------- opencv
class _OpenCVParams(_Params):
    uri: str = Field(min_length=1)        # file path, device index ("0") or stream URL
    hfov_deg: float = Field(50.0, gt=0, lt=170)
    fps: float | None = Field(None, gt=0, le=240)  # pace a file at this rate (None: the file's rate)
    realtime: bool = True                 # False: deliver as fast as the consumer takes them
    loop: bool = False                    # restart a file at its end
    max_frames: int | None = Field(None, gt=0)


@register_source("opencv")
class OpenCVFrameSource(FrameSource):
    """Any ``cv2.VideoCapture`` source, read on its own thread."""

    Params = _OpenCVParams

    def __init__(self, camera: str, params: _OpenCVParams, service: Any = None) -> None:
        super().__init__(camera, params, service)
        self._thread: threading.Thread | None = None
        self._halt = threading.Event()
        self._done = threading.Event()
        self.error: str | None = None

    @property
    def finished(self) -> bool:
        return self._done.is_set()

    def _open(self):
        import cv2

        uri = self.params.uri
        cap = cv2.VideoCapture(int(uri)) if uri.isdigit() else cv2.VideoCapture(uri)
        if not cap.isOpened():
            raise ConfigError(f"invalid config source.uri: cv2.VideoCapture cannot open {uri!r}")
        return cap

    def start(self, on_frame: FrameCallback) -> None:
        cap = self._open()  # fail at start, in the caller's thread, if the source cannot open
        self._halt.clear()
        self._done.clear()
        self._thread = threading.Thread(target=self._run, args=(cap, on_frame),
                                        name=f"opencv-source-{self.camera}", daemon=True)
        self._thread.start()

    def _run(self, cap, on_frame: FrameCallback) -> None:
        import cv2

        p = self.params
        stream_fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
        fps = p.fps or (stream_fps if stream_fps > 0 else 25.0)
        seq = 0
        t_start = time.monotonic()
        try:
            while not self._halt.is_set():
                ok, img = cap.read()
                if not ok:
                    if p.loop and seq > 0:
                        cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                        ok, img = cap.read()
                    if not ok:
                        break
                if img.ndim == 2:
                    img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
                h, w = img.shape[:2]
                fx = hfov_to_fx(p.hfov_deg, w)
                pos_ms = cap.get(cv2.CAP_PROP_POS_MSEC)
                stamp = seq / fps if (p.loop or not pos_ms or pos_ms <= 0) else pos_ms / 1000.0
                if p.realtime:
                    delay = t_start + seq / fps - time.monotonic()
                    if delay > 0 and self._halt.wait(delay):
                        break
                on_frame(Frame(camera=self.camera, seq=seq, sim_time=stamp, wall_time=time.time(),
                               width=w, height=h, pixel_format="bgr8", fx=fx, fy=fx, cx=w / 2.0,
                               cy=h / 2.0, renderer="opencv", pixels=img.tobytes()))
                seq += 1
                if p.max_frames is not None and seq >= p.max_frames:
                    break
        except Exception as exc:  # a broken stream ends the source; the service reports it
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            cap.release()
            self._done.set()

    def stop(self) -> None:
        self._halt.set()
        th, self._thread = self._thread, None
        if th is not None and th is not threading.current_thread():
            th.join(timeout=5.0)
