"""What every lip-sync estimator's ``predict`` starts from, and how it ends.

:func:`request` checks the alignment, lays out the output frames, resolves the ranges to clip to
(inside the range the model saw in training, and a rig's or given ones) and maps each phone to a trained one (:func:`phone_indices`: an unseen
phone backs off to its viseme class, one warning names them all); :meth:`Request.curves` brings
the rig's lips together over every bilabial (:mod:`dam.synthesis.contact`, for every method
alike), clips the synthesized values and makes them :class:`crossmap.Curves`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crossmap.core.curves import Curves

from dam.checks import as_alignment, clip_bounds, frame_times, target_ranges, warn_unseen
from dam.errors import DamError
from dam.model.closure import sealed_phones
from dam.phones.alignment import Alignment
from dam.phones.arpabet import SIL, VISEME_CLASS
from dam.synthesis.contact import lip_contact, touch_lips

__all__ = ["Request", "request", "phone_indices"]


def phone_indices(phones, counts, labels) -> tuple[np.ndarray, dict[str, str]]:
    """Index of each label in the trained ``phones``; unseen phones back off to the most frequent
    trained phone of their viseme class, else to SIL.

    Parameters
    ----------
    phones : sequence of str, the trained phones
    counts : (n_phones,) training occurrences of each
    labels : sequence of str, the phones to synthesize

    Returns
    -------
    idx : (n_labels,) int
    unseen : {phone: stand-in} for every unseen phone
    """
    index = {p: i for i, p in enumerate(phones)}
    unseen = {}
    for p in set(labels) - set(index):
        same = [q for q in phones if VISEME_CLASS[q] == VISEME_CLASS[p]]
        if same:
            unseen[p] = max(same, key=lambda q: (counts[index[q]], q))
        elif SIL in index:
            unseen[p] = SIL
        else:
            raise DamError(f"phone {p} was never seen in training, nor any phone of its viseme class "
                           f"({VISEME_CLASS[p]}), nor SIL; the model knows: {', '.join(phones)}")
    idx = np.array([index[p] if p in index else index[unseen[p]] for p in labels], dtype=np.int64)
    return idx, unseen


@dataclass(frozen=True, eq=False)
class Request:
    """A prediction to make.

    Attributes
    ----------
    alignment : Alignment
    fps : float
    times : (n_frames,) float64
        Output frames ``i / fps`` from 0 to the alignment's end.
    bounds : (n_controls, 2) float64 or None
        Ranges to clip each control to (:func:`dam.checks.clip_bounds`).
    phones : (n_phones,) int64
        Index of each occurrence's (stand-in) trained phone.
    contact : tuple or None
        The target rig's lips brought together (:func:`dam.synthesis.contact.lip_contact`).
    """

    alignment: Alignment
    fps: float
    times: np.ndarray
    bounds: np.ndarray | None
    phones: np.ndarray
    contact: tuple | None = None

    def curves(self, values, controls, *, starts=None, durations=None, hold=None) -> Curves:
        """The synthesized values with the rig's lips together over each bilabial's window, inside
        the bounds (:func:`dam.synthesis.contact.touch_lips`), clipped to the bounds, as Curves.

        Parameters
        ----------
        values : (n_frames, n_controls) float64 at ``times``; changed in place
        controls : sequence of str, n_controls
        starts, durations : (n_phones,) seconds, optional
            The phones' times where the estimator animated them elsewhere than the alignment has
            them (a DAM's re-estimated boundaries).
        hold : (n_phones,) seconds, optional
            Each occurrence's closure key's hold (:func:`dam.synthesis.synth.key_holds`).
        """
        if self.contact is not None:
            a = self.alignment
            touch_lips(values, self.times, a.starts if starts is None else starts,
                       a.durations if durations is None else durations, sealed_phones(a.labels),
                       self.contact, hold=hold, bounds=self.bounds)
        if self.bounds is not None:
            np.clip(values, self.bounds[:, 0], self.bounds[:, 1], out=values)
        return Curves(values, controls, self.fps)


def request(alignment, fps, *, trained_fps: float, controls, phones, counts, rig=None, ranges=None,
            trained_range=None, lips: bool = True) -> Request:
    """Check a prediction's inputs (see the module docstring); ``fps`` None means ``trained_fps``;
    ``trained_range (n_controls, 2)`` what the model saw in training (None: not known); ``lips``
    False leaves a rig's lips where the estimator put them (a DAM trained without its closure)."""
    alignment = as_alignment(alignment)
    fps = trained_fps if fps is None else fps
    idx, unseen = phone_indices(phones, counts, alignment.labels)
    warn_unseen(unseen)
    bounds = clip_bounds(trained_range, target_ranges(controls, rig, ranges))
    contact = lip_contact(rig, controls) if rig is not None and lips else None
    return Request(alignment, fps, frame_times(alignment, fps), bounds, idx, contact)
