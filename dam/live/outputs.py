"""Where live frames go: a curves file, OSC, Unreal's Live Link (the Live Link Face packet).

Every output takes :class:`~dam.live.synth.Frames` in order through ``send(frames)`` and is
closed by ``close()``; a send to a receiver that is gone is not an error (UDP has no receiver to
lose), so the stream goes on.

- :class:`CurvesRecorder`: the frames as :class:`crossmap.Curves`, written when the stream ends
  (atomically, any curves format crossmap writes: ``.csv`` ``.npz`` ``.anim`` ``.json`` ...).
- :class:`OscSender`: one OSC bundle per frame holding one message per ARKit blend shape the
  model drives, ``/<prefix><arkitName> <float>`` (``/jawOpen 0.42``, ``/mouthSmileLeft 0.1``), the
  layout of ARKit face-tracking OSC bridges (Face Cap, iFacialMocap, Live Link Face relays); a
  rig control without a side drives both ARKit sides, as in :mod:`crossmap.io.arkit`.
- :class:`LiveLinkSender`: the UDP packet the Live Link Face app sends and Unreal's "Apple ARKit
  Face" Live Link source reads on port 11111 (:func:`livelink_packet`).
"""

from __future__ import annotations

import socket
import struct
import uuid
from fractions import Fraction

import numpy as np

from crossmap.core.curves import Curves
from crossmap.io.arkit import ARKIT_NAMES, arkit_columns

from dam.errors import DamError

__all__ = ["arkit_matrix", "CurvesRecorder", "OscSender", "LiveLinkSender", "livelink_packet", "read_livelink_packet",
           "LIVELINK_VERSION", "LIVELINK_PORT", "parse_address"]

#: Live Link Face packet version (the app's since 2020) and Unreal's default listening port.
LIVELINK_VERSION = 6
LIVELINK_PORT = 11111
_N_LIVELINK = len(ARKIT_NAMES) + 9  # 52 blend shapes, then head yaw/pitch/roll and both eyes' yaw/pitch/roll


def parse_address(text: str, what: str) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port); errors name the option."""
    host, sep, port = str(text).rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise DamError(f"{what} {text!r}: expected HOST:PORT, e.g. 127.0.0.1:9000")
    return host, int(port)


def arkit_matrix(controls) -> np.ndarray:
    """(n_controls, 52): ``values @ M`` gives ARKit's 52 curves from the controls (ARKit or rig
    names), the mapping :func:`crossmap.io.arkit.arkit_columns` applies to whole curves."""
    K = len(controls)
    return arkit_columns(Curves(np.eye(K), list(controls), 60.0)) if K else np.zeros((0, len(ARKIT_NAMES)))


class CurvesRecorder:
    """Frames collected into Curves, saved to ``path`` (if any) when closed.

    Parameters
    ----------
    controls : sequence of str
    fps : float
    path : path, optional
    options : writer options for :func:`crossmap.io.save` (e.g. ``rig=`` for ``.glb``)
    """

    def __init__(self, controls, fps: float, path=None, **options):
        self.controls, self.fps, self.path, self.options = tuple(controls), float(fps), path, options
        self._chunks: list[np.ndarray] = []
        self.n_frames = 0

    def send(self, frames) -> None:
        if frames.first != self.n_frames:
            raise DamError(f"frames out of order: frame {frames.first} after {self.n_frames - 1}")
        if len(frames):
            self._chunks.append(frames.values.copy())
            self.n_frames += len(frames)

    def curves(self) -> Curves:
        values = np.concatenate(self._chunks) if self._chunks else np.zeros((0, len(self.controls)))
        return Curves(values, self.controls, self.fps)

    def close(self) -> None:
        if self.path is not None and self.n_frames:
            from crossmap.io import save

            save(self.curves(), self.path, **self.options)


class OscSender:
    """One OSC bundle per frame to ``host:port`` (python-osc over UDP).

    Parameters
    ----------
    controls : sequence of str, the model's controls
    host, port : the receiver
    prefix : str
        Put before every ARKit name (``"/"`` by default: ``/jawOpen``; e.g. ``"/face/"``).
    """

    def __init__(self, controls, host: str, port: int, *, prefix: str = "/"):
        from pythonosc.udp_client import SimpleUDPClient

        self.matrix = arkit_matrix(controls)
        self.columns = np.flatnonzero(np.abs(self.matrix).sum(axis=0) > 0)
        self.addresses = [f"{prefix}{ARKIT_NAMES[c]}" for c in self.columns]
        self._client = SimpleUDPClient(host, port)

    def send(self, frames) -> None:
        from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
        from pythonosc.osc_message_builder import OscMessageBuilder

        for row in frames.values @ self.matrix[:, self.columns]:
            bundle = OscBundleBuilder(IMMEDIATELY)
            for address, value in zip(self.addresses, row.tolist()):
                msg = OscMessageBuilder(address=address)
                msg.add_arg(value, "f")
                bundle.add_content(msg.build())
            try:
                self._client.send(bundle.build())
            except OSError:  # nobody listening (ICMP port unreachable): the stream goes on
                pass

    def close(self) -> None:
        self._client._sock.close()


def livelink_packet(values, frame: int, fps: float, *, subject: str = "dam", device: str = "") -> bytes:
    """One Live Link Face UDP packet (version 6), all numbers big-endian.

    ``uint8`` version, ``int32`` byte length + UTF-8 device id, ``int32`` length + subject name,
    the frame time (``int32`` frame number, ``float32`` sub-frame, ``int32`` rate numerator and
    denominator), ``uint8`` count (61) and 61 ``float32``: the 52 ARKit blend shapes in Apple's
    order, then head yaw, pitch, roll and the left and right eyes' yaw, pitch, roll.

    Epic publishes no specification of it: this is the layout Unreal's own reader
    (``AppleARKitLiveLinkSource.cpp``, AppleARKitFaceSupport plugin) accepts, as the open
    implementations that talk to it (PyLiveLinkFace, the Live Link Face packet decoders of
    OpenMoBu and others) write it.

    Parameters
    ----------
    values : (52,) or (61,) ARKit curves (rotations 0 when only 52)
    frame : frame number; fps : frame rate (a ratio of integers, e.g. 60 or 30000/1001)
    """
    values = np.asarray(values, dtype=">f4").ravel()
    if values.shape not in ((len(ARKIT_NAMES),), (_N_LIVELINK,)):
        raise DamError(f"a Live Link frame holds {len(ARKIT_NAMES)} or {_N_LIVELINK} values, got {values.shape[0]}")
    values = np.r_[values, np.zeros(_N_LIVELINK - len(values), ">f4")].astype(">f4")
    rate = Fraction(fps).limit_denominator(1001)
    dev, sub = device.encode(), subject.encode()
    return (struct.pack(">Bi", LIVELINK_VERSION, len(dev)) + dev + struct.pack(">i", len(sub)) + sub
            + struct.pack(">ifiiB", int(frame), 0.0, rate.numerator, rate.denominator, _N_LIVELINK)
            + values.tobytes())


def read_livelink_packet(data: bytes) -> dict:
    """The fields of a :func:`livelink_packet` (``version, device, subject, frame, sub_frame,
    fps, values (61,)``); a packet of another layout is a DamError."""
    try:
        version, n = struct.unpack_from(">Bi", data, 0)
        pos = 5
        device = data[pos:pos + n].decode()
        pos += n
        (n,) = struct.unpack_from(">i", data, pos)
        subject = data[pos + 4:pos + 4 + n].decode()
        pos += 4 + n
        frame, sub, num, den, count = struct.unpack_from(">ifiiB", data, pos)
        pos += 17
        values = np.frombuffer(data, ">f4", count, pos).astype(np.float64)
    except (struct.error, ValueError, UnicodeDecodeError) as e:
        raise DamError(f"not a Live Link Face packet ({e})") from None
    if version != LIVELINK_VERSION or pos + 4 * count != len(data):
        raise DamError(f"not a Live Link Face v{LIVELINK_VERSION} packet (version {version}, {len(data)} bytes)")
    return {"version": version, "device": device, "subject": subject, "frame": frame, "sub_frame": sub,
            "fps": num / den, "values": values}


class LiveLinkSender:
    """Frames as Live Link Face packets to Unreal (``host:port``, default port 11111).

    Parameters
    ----------
    controls : the model's controls (ARKit or rig names; each must have an ARKit counterpart)
    fps : float
    host, port : where Unreal listens
    subject : the Live Link subject name Unreal shows
    """

    def __init__(self, controls, fps: float, host: str, port: int = LIVELINK_PORT, *, subject: str = "dam"):
        try:
            self.matrix = arkit_matrix(controls)
        except Exception as e:
            raise DamError(f"Live Link needs ARKit blend shapes: {e}") from None
        self.fps, self.subject, self.device = float(fps), subject, str(uuid.uuid4()).upper()
        self._address = (host, port)
        self._sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, frames) -> None:
        for i, row in zip(frames.indices.tolist(), frames.values @ self.matrix):
            try:
                self._sock.sendto(livelink_packet(row, i, self.fps, subject=self.subject, device=self.device),
                                  self._address)
            except OSError:  # nobody listening: the stream goes on
                pass

    def close(self) -> None:
        self._sock.close()
