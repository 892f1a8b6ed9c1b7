"""Live lip-sync: speech in, control curves out in real time with bounded latency.

The pipeline, one module per stage:

- :mod:`dam.live.phones`: streaming phones (pocketsphinx decoding chunk by chunk, voice activity,
  stability), or a known alignment played phone by phone;
- :mod:`dam.live.synth`: DAM synthesis over a sliding window with bounded lookahead; frames leave
  in order and are never revised;
- :mod:`dam.live.outputs`: a curves file, OSC, Unreal Live Link (the Live Link Face packet);
- :mod:`dam.live.server`: the page that animates the character's morph targets over a WebSocket;
- :mod:`dam.live.session`: audio or a script through all of it, timed (latency, real-time factor);
- :mod:`dam.live.cli`: ``dam live``.
"""

from dam.live.phones import PhoneUpdate, RecognizedPhones, ScriptedPhones
from dam.live.session import LiveReport, stream_alignment, stream_audio
from dam.live.synth import DEFAULT_LOOKAHEAD, Frames, StreamingSynth

__all__ = ["PhoneUpdate", "RecognizedPhones", "ScriptedPhones", "StreamingSynth", "Frames", "DEFAULT_LOOKAHEAD",
           "LiveReport", "stream_audio", "stream_alignment"]
