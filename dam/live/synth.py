"""Streaming DAM synthesis with bounded lookahead: frames leave in order, once, never revised.

The synthesizer holds the phones a source (:mod:`dam.live.phones`) has reported: the final ones
and the provisional tail. Frame ``i`` (time ``t_i = i / fps``) is emitted as soon as

- the audio has reached ``t_i + lookahead`` (the fixed bound on latency), or
- every phone that can reach ``t_i`` is final: no phone still to come can have a dominance above
  the model's cut-off at ``t_i`` (only true of narrow dominances, ``exp(-c^e / (σ² + ε)) <
  cutoff``: a phone not yet heard starts after the audio reached, so its local time at ``t_i`` is
  below 0), and the phones that can are final,

whichever comes first. It is the offline concatenation (:func:`dam.synthesis.synth.blend`, the
same kernel, the same parameters) over the phones known when it is emitted: the phones after
the audio reached are missing from its sums, and the last phone ends, provisionally, where the
audio does (a speech phone just begun: after this speaker's typical phone duration). Phones the
source expects next (``PhoneUpdate.upcoming``, from a transcript) follow it in the sums, each as
long as this speaker's typical phone, so a frame anticipates the mouth shapes it has not heard
(benchmarks/RESULTS.md: on the virtual actor at 150 ms lookahead the streamed error against
offline fell from 1.127x to 1.059x with five phones ahead). Only a window of phones is kept: those whose extent
(:func:`dam.model.dominance.phone_extents`) can still reach an unemitted frame.

Short pauses (the model's ``short_pause``): a pause between speech phones shorter than it goes to
its neighbours as offline (:func:`dam.phones.alignment.without_short_pauses`) once it is final,
and already while it is provisional once speech follows it (the recognizer lags the audio, so a
pause of 80 ms was still growing in the tail when its frames were due: shown, it closed the lips
for them; benchmarks/RESULTS.md, streamed mouthPucker against offline 0.820 -> 0.866 at 150 ms);
frames already sent saw it, and frames the speech phone before it reaches wait while its end may
still move.

Modes: a phone's mode is settled when the phone becomes final, by the cheapest path
(:func:`dam.synthesis.search.select_modes`) over the phones not yet settled, the last settled one's mode
fixed: a short-horizon search whose horizon is the provisional tail (a short pause in it already
given away), so a mode can differ from offline's where the recognizer later changes its mind.
"""

from __future__ import annotations

from math import exp

import numpy as np

from dam.checks import clip_bounds, target_ranges, warn_unseen
from dam.errors import DamError
from dam.model import dominance as dm
from dam.model.closure import SEAL_MIN, hold_windows, sealed_phones
from dam.phones.alignment import Interval, fold_short_pauses
from dam.phones.arpabet import SIL
from dam.synthesis.contact import lip_contact, touch_lips
from dam.synthesis.request import phone_indices
from dam.synthesis.search import select_modes
from dam.synthesis.synth import blend, closure_setting, key_holds, mode_costs, own_closure

__all__ = ["DEFAULT_LOOKAHEAD", "Frames", "StreamingSynth"]

#: Seconds of audio after a frame's time before it is emitted anyway (benchmarks/bench_live.py on
#: the shared recordings, the default DAM: 150 ms gives a p95 latency of 163 ms wall, inside the
#: 250 ms bar, and lip correlations with offline synthesis of 0.88-0.93; at 100 ms, p95 110 ms,
#: mouthClose falls to 0.84, below the 0.85 bar; at 200 ms 0.90-0.93).
DEFAULT_LOOKAHEAD = 0.15
#: A provisional speech phone is taken to last at least the mean of the last TYPICAL_OF final
#: speech phones' durations (TYPICAL_DURATION before there are any): cut at the audio reached, its
#: dominance would peak too early (virtual-actor NRMSE against the truth at 100 ms, DESIGN.md's
#: DAM: 0.771 without it, 0.766 with it).
TYPICAL_OF = 20
TYPICAL_DURATION = 0.08


class Frames:
    """Consecutive frames emitted together.

    Attributes
    ----------
    first : int
        Index of the first frame (frame ``i`` is at ``i / fps`` seconds).
    values : (n, n_controls) float64
    audio_time : float
        Audio seconds reached when they were emitted.
    """

    __slots__ = ("first", "values", "audio_time")

    def __init__(self, first: int, values: np.ndarray, audio_time: float):
        self.first, self.values, self.audio_time = first, values, audio_time

    def __len__(self) -> int:
        return len(self.values)

    @property
    def indices(self) -> np.ndarray:
        return np.arange(self.first, self.first + len(self.values))


class StreamingSynth:
    """DAM synthesis of a phone stream, frame by frame, with bounded lookahead.

    Parameters
    ----------
    model : DamModel (or a fitted :class:`dam.DAM`)
    fps : float, optional
        Output frame rate (default: the model's training rate).
    lookahead : float
        Seconds: the most a frame waits for the audio after its own time.
    rig, ranges : optional
        Clip the controls, as :func:`dam.synthesis.synth.synthesize` does (always inside the
        training range of an estimator that carries one, ``training_range_``); with a rig, its
        lips meet over every bilabial, as offline.
    """

    def __init__(self, model, fps: float | None = None, *, lookahead: float = DEFAULT_LOOKAHEAD, rig=None,
                 ranges=None):
        trained = getattr(model, "training_range_", None)
        model = getattr(model, "model_", model)
        if not hasattr(model, "coef"):
            raise DamError(f"streaming synthesis needs a DAM, got a {type(model).__name__}")
        self.model = model
        self.fps = float(model.fps if fps is None else fps)
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise DamError(f"fps must be a positive number, got {fps!r}")
        if not (np.isfinite(lookahead) and lookahead >= 0):
            raise DamError(f"lookahead must be >= 0 seconds, got {lookahead!r}")
        self.lookahead = float(lookahead)
        self.bounds = clip_bounds(trained, target_ranges(model.controls, rig, ranges))
        lips = rig is not None and closure_setting(model) is not False
        self.contact = lip_contact(rig, model.controls) if lips else None
        self._own = own_closure(model, rig, self.contact)       # the model's keys and seal, as offline
        st = model.settings
        sigma_max = float(model.sigma.max())       # the widths before the centres: anticipation
        # can a phone not heard yet (local time < 0 at the frame) reach the cut-off there? (the
        # strongest magnitude and the widest σ bound every phone's reach; with a fall-off measured
        # partly in seconds, an unheard phone's duration, hence its reach, is unknown: assume it can)
        lm_max = 0.0 if model.log_magnitude is None else float(model.log_magnitude.max())
        self._future_reaches = bool(st["timebase"]) or exp(
            lm_max - st["centre"] ** st["exponent"] / (sigma_max ** 2 + st["eps"])) >= st["cutoff"]
        self._phones: list[Interval] = []   # final phones still in the window
        self._modes: list[int] = []         # their settled modes
        self._tail: tuple = ()
        self._upcoming: tuple = ()          # labels expected after the tail
        self._time = 0.0
        self._next = 0                      # index of the next frame to emit
        self._unseen: dict[str, str] = {}
        self._durations: list[float] = []   # of the last final speech phones
        self._closed: dict = {}             # bilabial start -> whether its hold window was closed
        self._resume = None                 # (start, end, middle) of a short pause given away

    @property
    def _typical(self) -> float:
        """Mean duration of the speaker's last final speech phones (a default before any)."""
        return float(np.mean(self._durations)) if self._durations else TYPICAL_DURATION

    def _extents(self, phones):
        idx, unseen = phone_indices(self.model.phones, self.model.counts, [p.label for p in phones])
        if set(unseen) - set(self._unseen):
            self._unseen.update(unseen)
            warn_unseen(unseen)
        s = np.array([p.start for p in phones])
        d = np.array([p.end - p.start for p in phones])
        st = self.model.settings
        # per phone the widest σ and the strongest magnitude of its controls: a bound on its reach
        widest = np.maximum(self.model.sigma, self.model.sigma_after)[idx].max(axis=1)
        r = dm.reach_radius(widest, eps=st["eps"], exponent=st["exponent"], cutoff=st["cutoff"],
                            log_magnitude=0.0 if self.model.log_magnitude is None else
                            self.model.log_magnitude[idx].max(axis=1)) / dm.time_scale(d, st["timebase"])
        lo, hi = dm.phone_extents(s, d, r, centre=st["centre"])
        return idx, s, d, lo, hi

    def _settle_modes(self, n_new: int, phones) -> np.ndarray:
        """Modes of ``phones`` (the window's, then the provisional and expected ones): settled
        ones kept, the new final ones settled now."""
        idx, _ = phone_indices(self.model.phones, self.model.counts, [p.label for p in phones])
        n_settled = len(self._modes)
        if self.model.n_modes[idx].max() == 1:
            self._modes += [0] * n_new
            return np.zeros(len(phones), dtype=np.int64)
        a = max(n_settled - 1, 0)          # the horizon: from the last settled phone on
        labels = [p.label for p in phones[a:]]
        unary, pair = mode_costs(self.model, idx[a:], labels, np.array([p.end - p.start for p in phones[a:]]))
        if n_settled:
            pinned = np.full(unary.shape[1], np.inf)
            pinned[self._modes[-1]] = unary[0, self._modes[-1]]
            unary[0] = pinned
        path = select_modes(unary, pair)[0]
        self._modes += path[n_settled - a:n_settled - a + n_new].tolist()
        return np.r_[np.asarray(self._modes[:a], dtype=np.int64), path]

    def push(self, update) -> Frames:
        """Take a :class:`~dam.live.phones.PhoneUpdate`; returns the frames it lets out (maybe none)."""
        if update.time < self._time - 1e-9:
            raise DamError(f"phone updates must move forward in time: {update.time:.3f}s after {self._time:.3f}s")
        end = self._resume[1] if self._resume is not None else self._phones[-1].end if self._phones else 0.0
        for p in update.final:
            if abs(p.start - end) > 1e-6:
                raise DamError(f"final phone {p.label} starts at {p.start:.3f}s, not where the last one ended "
                               f"({end:.3f}s)")
            end = p.end
        self._time = update.time
        n_before = len(self._phones)
        for p in update.final:
            self._append(p)
        self._durations += [p.end - p.start for p in update.final if p.label != SIL]
        del self._durations[:-TYPICAL_OF]
        self._tail = tuple(update.provisional)
        self._upcoming = tuple(update.upcoming)
        return self._emit(len(self._phones) - n_before, self._due(), self._time)

    def _append(self, p) -> None:
        """A final phone into the window. A pause after a speech phone shorter than the model's
        ``short_pause`` goes to its neighbours, as offline (:func:`dam.phones.alignment.without_short_pauses`):
        the phone before it ends at its middle at once, the next one will start there (frames
        already sent saw the pause, the rest do not); a stream that ends in it keeps it."""
        ph = self._phones
        if self._resume is not None and p.label == SIL:  # a pause after the pause: it stays one
            self._keep_pause()
        elif self._resume is not None:                   # the phone after a pause given away
            p = Interval(self._resume[2], p.end, p.label)
            self._resume = None
        if p.label == SIL and ph and ph[-1].label != SIL and p.duration < self.model.settings.get("short_pause", 0.0):
            middle = 0.5 * (p.start + p.end)
            ph[-1] = Interval(ph[-1].start, middle, ph[-1].label)
            self._resume = (p.start, p.end, middle)
            return
        ph.append(p)

    def _keep_pause(self) -> None:
        """The pause given away is a phone again (no speech phone came after it)."""
        start, end, _ = self._resume
        self._phones[-1] = Interval(self._phones[-1].start, start, self._phones[-1].label)
        self._phones.append(Interval(start, end, SIL))
        self._resume = None

    def finish(self, end: float | None = None) -> Frames:
        """All frames left, through ``end`` (default: the last phone's end), the phones all final."""
        self._tail = self._upcoming = ()
        if self._resume is not None:                     # the stream ended in the pause: it stays one
            self._keep_pause()
        last = self._phones[-1].end if self._phones else self._time
        end = last if end is None else end
        return self._emit(0, int(np.floor(end * self.fps + 1e-9)), max(self._time, end))

    def _end_may_move(self) -> bool:
        """Whether the last final phone, speech, may still end elsewhere: a short pause may follow
        it (nothing heard after it yet, or a pause still short), or one given away may become a
        phone again (nothing after it yet, or another pause)."""
        short = self.model.settings.get("short_pause", 0.0)
        if not (short > 0 and self._phones and self._phones[-1].label != SIL):
            return False
        nxt = self._tail[0] if self._tail else None
        if self._resume is not None:
            return nxt is None or nxt.label == SIL
        return nxt is None or (nxt.label == SIL and nxt.duration < short)

    def _due(self) -> int:
        """Index of the last frame that may leave now."""
        due = int(np.floor((self._time - self.lookahead) * self.fps + 1e-9))
        if not self._future_reaches and self._phones:
            # frames before the last final phone (which sees its next neighbour) and before the
            # provisional phones' reach depend on final phones only; a speech phone whose end a
            # short pause may still move counts as provisional
            settled = self._phones[-1].start
            idx, s, d, lo, _ = self._extents(self._known(self._provisional))
            first = len(self._phones) - 1 if self._end_may_move() else len(self._phones)
            if first < len(lo):
                settled = min(settled, float(lo[first:].min()))
            if self._own and self.model.closure is not None:
                # a hold window is judged whole: none may start leaving before its end is settled
                _, t_lo, t_hi = hold_windows(s, d, idx, self.model.closure[0], self.model.closure[2])
                open_ = t_hi > settled
                if open_.any():
                    settled = min(settled, float(t_lo[open_].min()))
            if (self._own and self.model.seal is not None) or self.contact is not None:
                # a bilabial not final yet (it starts after the last final phone ends) seals and
                # touches frames up to half its window before its start: a key's hold or SEAL_MIN
                longest = 0.0 if self.model.closure is None else float(self.model.closure[2].max())
                settled = min(settled, self._phones[-1].end - 0.5 * max(SEAL_MIN, longest))
            if np.isfinite(settled):
                due = max(due, int(np.ceil(settled * self.fps - 1e-9)) - 1)
        return due

    @property
    def _provisional(self) -> list[Interval]:
        """The provisional phones, the first starting where a pause given away left off."""
        tail = list(self._tail)
        if tail and self._resume is not None and tail[0].label != SIL and abs(tail[0].start - self._resume[1]) < 1e-6:
            tail[0] = Interval(self._resume[2], tail[0].end, tail[0].label)
        return tail

    def _sums(self) -> list[Interval]:
        """Every phone in the sums: the window's final ones and the provisional ones
        (:meth:`_known`), a speech phone just begun lasting as long as this speaker's phones do,
        then the expected ones, each that long."""
        phones = self._known(self._provisional)
        typical = self._typical
        if len(phones) > len(self._phones) and phones[-1].label != SIL and phones[-1].duration < typical:
            phones[-1] = Interval(phones[-1].start, phones[-1].start + typical, phones[-1].label)
        t = phones[-1].end if phones else self._time
        for label in self._upcoming:
            phones.append(Interval(t, t + typical, label))
            t += typical
        return phones

    def _known(self, provisional) -> list[Interval]:
        """The window's final phones, then ``provisional``; a pause among them between speech phones
        shorter than the model's ``short_pause`` given to its neighbours as offline: the recognizer
        has seen it end, though it is not final yet (the last final phone may then end later here,
        at the pause's middle). A pause still going on at the tail's end is kept, whatever phones
        are expected after it."""
        short = self.model.settings.get("short_pause", 0.0)
        if not (short > 0 and provisional):
            return self._phones + list(provisional)
        folded = fold_short_pauses(self._phones[-1:] + list(provisional), short)
        return self._phones[:-1] + [Interval(*p) for p in folded]

    def _emit(self, n_new: int, last: int, audio_time: float) -> Frames:
        phones = self._sums()
        K = len(self.model.controls)
        if last < self._next or not phones:
            if n_new:
                self._settle_modes(n_new, phones)
            return Frames(self._next, np.zeros((0, K)), audio_time)
        modes = self._settle_modes(n_new, phones)
        idx, s, d, lo, hi = self._extents(phones)
        times = np.arange(self._next, self._through(last, s, d, idx) + 1) / self.fps
        values = blend(self.model, times, s, d, idx, modes, decisions=self._closed, closure=self._own)
        if self.contact is not None:       # as offline (dam.synthesis.request.Request.curves)
            touch_lips(values, times, s, d, sealed_phones([p.label for p in phones]), self.contact,
                       hold=key_holds(self.model, idx), bounds=self.bounds)
        values = values[:last + 1 - self._next]
        if self.bounds is not None:
            np.clip(values, self.bounds[:, 0], self.bounds[:, 1], out=values)
        frames = Frames(self._next, values, audio_time)
        self._next = last + 1
        self._forget(hi)
        return frames

    def _through(self, last: int, s, d, idx) -> int:
        """The last frame to synthesize for frames ``_next..last``: through the end of every
        bilabial hold window they reach, so that a window is judged whole (and once)."""
        if not self._own or self.model.closure is None:
            return last
        key, _, hold = self.model.closure
        _, t_lo, t_hi = hold_windows(s, d, idx, key, hold)
        reach = (t_lo <= (last + 1) / self.fps) & (t_hi >= (self._next - 1) / self.fps)
        return max(last, int(np.floor(t_hi[reach].max() * self.fps + 1e-9)) + 1) if reach.any() else last

    def _forget(self, hi) -> None:
        """Drop the final phones that no frame still to come can see (the last settled one stays:
        the mode search starts from it)."""
        seen = hi[:len(self._phones)] >= self._next / self.fps
        keep = min(int(np.argmax(seen)) if seen.any() else len(seen), len(self._modes) - 1)
        if keep > 0:
            del self._phones[:keep]
            del self._modes[:keep]
            first = self._phones[0].start
            self._closed = {t: c for t, c in self._closed.items() if t >= first}
