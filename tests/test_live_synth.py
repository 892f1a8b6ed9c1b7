"""Streaming DAM synthesis (dam.live.synth): bad arguments and updates, then streaming against
offline synthesis: equal at unbounded lookahead, frames in order and once at the lookahead, early
frames when dominance is narrow, the cost of a late recognizer."""

import numpy as np
import pytest

from dam.errors import DamError
from dam.live.phones import PhoneUpdate, ScriptedPhones
from dam.live.synth import StreamingSynth
from dam.phones.alignment import Alignment, without_short_pauses
from dam.synthesis.synth import synthesize

from fixtures import LIVE_LABELS, lip_model, random_alignment


def collect(frames_list):
    idx = np.concatenate([f.indices for f in frames_list])
    return idx, np.concatenate([f.values for f in frames_list])


def play(model, alignment, lookahead, step=0.01, reveal=0.0, upcoming=0, times=None, rig=None):
    """Stream ``alignment`` by hand, an update every ``step`` seconds (or at the audio ``times``);
    returns (indices, values, audio time of each frame's emission)."""
    source = ScriptedPhones(alignment, reveal=reveal, upcoming=upcoming)
    synth = StreamingSynth(model, lookahead=lookahead, rig=rig)
    out, when = [], []
    if times is None:
        times = np.minimum(np.arange(1, int(np.ceil(alignment.end / step - 1e-9)) + 1) * step, alignment.end)
    for t in times:
        f = synth.push(source.advance(t))
        out.append(f)
        when += [t] * len(f)
    for f in (synth.push(source.finish()), synth.finish()):
        out.append(f)
        when += [alignment.end] * len(f)
    return (*collect(out), np.array(when))


def test_bad_synthesis_arguments_and_updates():
    m = lip_model()
    with pytest.raises(DamError, match="lookahead must be >= 0 seconds"):
        StreamingSynth(m, lookahead=-0.1)
    with pytest.raises(DamError, match="fps must be a positive number"):
        StreamingSynth(m, fps=0)
    with pytest.raises(DamError, match="needs a DAM, got a str"):
        StreamingSynth("model")
    s = StreamingSynth(m)
    s.push(PhoneUpdate(0.2, (Alignment([(0, 0.2, "AA")]).phones[0],)))
    with pytest.raises(DamError, match="must move forward in time: 0.100s after 0.200s"):
        s.push(PhoneUpdate(0.1))
    with pytest.raises(DamError, match="final phone B starts at 0.300s, not where the last one ended"):
        s.push(PhoneUpdate(0.4, (Alignment([(0.3, 0.4, "B")]).phones[0],)))
    with pytest.raises(DamError, match="reveal must be >= 0"):
        ScriptedPhones(Alignment([(0, 1, "SIL")]), reveal=-1)
    for bad in (-1, 1.5):
        with pytest.raises(DamError, match="upcoming must be a count of phones >= 0"):
            ScriptedPhones(Alignment([(0, 1, "SIL")]), upcoming=bad)


def test_a_transcript_tells_the_next_phones_but_not_the_pauses_between_words():
    a = Alignment([(0, 0.1, "SIL"), (0.1, 0.2, "B"), (0.2, 0.3, "IY"), (0.3, 0.5, "SIL"), (0.5, 0.6, "S"),
                   (0.6, 0.7, "T"), (0.7, 0.8, "SIL")])
    source = ScriptedPhones(a, upcoming=3)
    assert source.advance(0.05).upcoming == ()                      # in a pause: its length is unknown
    assert source.advance(0.15).upcoming == ("IY", "S", "T")        # the words to come, pauses skipped
    update = source.advance(0.25)
    assert [p.label for p in update.provisional] == ["IY"] and update.upcoming == ("S", "T", "SIL")  # then it ends
    assert ScriptedPhones(a).advance(0.25).upcoming == ()
    spoken_to_the_end = Alignment([(0, 0.1, "SIL"), (0.1, 0.2, "B"), (0.2, 0.3, "IY")])
    assert ScriptedPhones(spoken_to_the_end, upcoming=3).advance(0.15).upcoming == ("IY",)   # no pause after it


@pytest.mark.parametrize("n_modes", [None, [1, 2, 3] * 13 + [2]])
def test_unbounded_lookahead_is_offline_synthesis(n_modes):
    m = lip_model(1, n_modes=n_modes)
    a = random_alignment(LIVE_LABELS * 2, np.random.default_rng(2))
    assert len(without_short_pauses(a, m.settings["short_pause"])) < len(a)      # short pauses given away too
    idx, values, _ = play(m, a, lookahead=1e9, step=0.013)
    offline = synthesize(m, a).values
    assert (idx == np.arange(len(offline))).all()     # every frame once, in order
    np.testing.assert_allclose(values, offline, rtol=0, atol=1e-12)


def test_frames_leave_at_the_lookahead_in_order_and_once():
    m = lip_model(3)
    a = random_alignment(LIVE_LABELS, np.random.default_rng(4))
    for L in (0.0, 0.05, 0.12):
        idx, values, when = play(m, a, lookahead=L, step=0.01)
        t = idx / m.fps
        assert (idx == np.arange(len(idx))).all() and len(idx) == int(np.floor(a.end * m.fps + 1e-9)) + 1
        wait = when - t
        body = when < a.end                           # frames let out at the end of the stream wait less
        assert (wait[body] >= L - 1e-9).all() and (wait[body] <= L + 0.01 + 1e-9).all()
    # a frame, once out, is what it was: shorter lookahead changes values, never the frames already sent
    assert not np.allclose(values, synthesize(m, a).values)


def test_narrow_dominance_lets_frames_out_before_the_lookahead():
    """When no phone still to come can reach a frame, it leaves as soon as its phones are final,
    and it is exactly the offline frame."""
    m = lip_model(5, timebase=0.0)                     # in local time, an unheard phone's reach is known
    m.sigma[:] = 0.05                                  # exp(-0.25 / (0.0025 + 1e-4)) < 1e-6
    a = random_alignment(LIVE_LABELS, np.random.default_rng(6))
    idx, values, when = play(m, a, lookahead=10.0)
    np.testing.assert_allclose(values, synthesize(m, a).values, atol=1e-12)
    early = when < a.end
    assert early.mean() > 0.5 and (when[early] - idx[early] / m.fps < 0.5).all()


def test_short_pauses_stream_exactly_as_offline_with_narrow_dominance():
    """A pause given to its neighbours moves the end of the speech phone before it: no frame that
    phone reaches leaves while that may still happen (an update exactly at a boundary, before the
    pause is heard; a short pause then a long one, which keeps it)."""
    m = lip_model(5, timebase=0.0)
    m.sigma[:] = 0.2                                   # narrow enough to let frames out early, not to ignore the next phone

    def phones(*spec):
        ends = np.cumsum([d for _, d in spec])
        return Alignment([(e - d, e, label) for (label, d), e in zip(spec, ends)])

    at_boundary = phones(("SIL", .25), ("AA", .25), ("IY", .25), ("SIL", .0625), ("B", .25), ("IY", .25), ("SIL", .25))
    short_long = phones(("SIL", .25), ("AA", .25), ("IY", .25), ("SIL", .0625), ("SIL", .5), ("B", .25), ("IY", .25))
    for a, times in ((at_boundary, [0.25, 0.5, 0.75, 0.8125, 1.0625, 1.3125, 1.5625]), (short_long, None)):
        idx, values, when = play(m, a, lookahead=1e9, times=times)
        np.testing.assert_allclose(values, synthesize(m, a).values, rtol=0, atol=1e-12)
        assert (when < a.end).any()                    # some frames did leave early
    assert len(without_short_pauses(at_boundary, m.settings["short_pause"])) < len(at_boundary)


def test_streaming_costs_little_on_a_delayed_recognizer():
    """A 30 ms late recognizer at 100 ms lookahead stays near offline synthesis (random DAM)."""
    m = lip_model(7)
    a = random_alignment(LIVE_LABELS * 3, np.random.default_rng(8))
    offline = synthesize(m, a).values
    _, late, _ = play(m, a, lookahead=0.1, reveal=0.03)
    _, none, _ = play(m, a, lookahead=0.0)
    err = lambda v: np.sqrt(((v - offline) ** 2).mean()) / offline.std()  # noqa: E731
    assert err(late) < 0.5 * err(none) and err(late) < 0.3


def test_expected_phones_bring_streaming_closer_to_offline_and_frames_stay_in_order():
    m = lip_model(9)
    speech = [p for p in LIVE_LABELS if p != "SIL"]
    a = random_alignment(["SIL"] + speech * 3 + ["SIL"], np.random.default_rng(10))   # a phrase: no pause to guess
    offline = synthesize(m, a).values
    err = lambda v: np.sqrt(((v - offline) ** 2).mean()) / offline.std()  # noqa: E731
    _, unheard, _ = play(m, a, lookahead=0.1)
    idx, expected, when = play(m, a, lookahead=0.1, upcoming=3)
    assert (idx == np.arange(len(offline))).all()
    assert err(expected) < 0.8 * err(unheard)
    _, everything, _ = play(m, a, lookahead=1e9, upcoming=3)      # once heard, the guesses are gone
    np.testing.assert_allclose(everything, offline, rtol=0, atol=1e-12)


def test_a_provisional_short_pause_that_speech_has_ended_is_given_away():
    """The recognizer has seen a short pause end (speech after it) before the pause is final: the
    frames let out then are those of the same phones with the pause's halves in its neighbours,
    as offline; with ``short_pause`` 0 the pause shows."""
    m = lip_model(11)
    pause = PhoneUpdate(0.9, Alignment([(0, 0.25, "SIL"), (0.25, 0.5, "AA")]).phones,   # B longer than the
                        Alignment([(0.5, 0.5625, "SIL"), (0.5625, 0.9, "B")]).phones)  # typical phone: as heard
    given = PhoneUpdate(0.9, Alignment([(0, 0.25, "SIL"), (0.25, 0.53125, "AA")]).phones,
                        Alignment([(0.53125, 0.9, "B")]).phones)
    assert 0.0625 < m.settings["short_pause"]
    streamed, reference = StreamingSynth(m, lookahead=0.15).push(pause), StreamingSynth(m, lookahead=0.15).push(given)
    assert streamed.indices[-1] / m.fps > 0.5         # frames in the pause left
    np.testing.assert_allclose(streamed.values, reference.values, rtol=0, atol=1e-12)
    going_on = PhoneUpdate(0.56, pause.final, Alignment([(0.5, 0.56, "SIL")]).phones, ("B", "IY"))
    kept = StreamingSynth(m, lookahead=0.15).push(going_on)   # a pause not yet ended stays, phones expected or not
    m.settings["short_pause"] = 0.0
    assert not np.allclose(StreamingSynth(m, lookahead=0.15).push(pause).values, reference.values)
    np.testing.assert_allclose(StreamingSynth(m, lookahead=0.15).push(going_on).values, kept.values, rtol=0, atol=1e-12)
