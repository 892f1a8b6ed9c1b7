import json

import numpy as np
import pytest

from crossmap.errors import FileAccessError
from dam.phones.alignment import (Alignment, fold_short_pauses, read_textgrid, snap_boundaries, without_short_pauses,
                                  write_textgrid)
from dam.errors import DamError, FormatError

from fixtures import SHARED


def _alignment():
    return Alignment([(0, 0.3, "sil"), (0.3, 0.4, "DH"), (0.4, 0.5, "AH0"), (0.5, 0.62, "K"),
                      (0.62, 0.8, "AE1"), (0.8, 0.9, "T"), (0.9, 1.3, "")],
                     [(0.3, 0.5, "the"), (0.5, 0.9, "cat")])


def test_bad_alignments():
    with pytest.raises(DamError, match="at least one phone"):
        Alignment([])
    with pytest.raises(DamError, match="overlap"):
        Alignment([(0, 0.5, "AA"), (0.4, 0.6, "B")])
    with pytest.raises(DamError, match="no duration"):
        Alignment([(0, 0.0, "AA")])
    with pytest.raises(DamError, match="unknown phone"):
        Alignment([(0, 1, "XX")])


def test_textgrid_round_trip(tmp_path):
    a = _alignment()
    write_textgrid(a, tmp_path / "a.TextGrid")
    b = read_textgrid(tmp_path / "a.TextGrid")
    assert b.labels == ["SIL", "DH", "AH", "K", "AE", "T", "SIL"]
    assert [w.label for w in b.words] == ["the", "cat"]
    assert b.starts == pytest.approx(a.starts) and b.durations == pytest.approx(a.durations)


def test_textgrid_gaps_and_silence_spellings(tmp_path):
    from praatio import textgrid

    tg = textgrid.Textgrid()
    tg.addTier(textgrid.IntervalTier("phones", [(0.2, 0.3, "B"), (0.3, 0.4, "sp"), (0.5, 0.6, "AA1")], 0, 1))
    tg.save(str(tmp_path / "g.TextGrid"), format="short_textgrid", includeBlankSpaces=False)
    a = read_textgrid(tmp_path / "g.TextGrid")
    assert a.labels == ["SIL", "B", "SIL", "AA", "SIL"]
    assert a.phones[2].start == pytest.approx(0.3) and a.phones[2].end == pytest.approx(0.5)


def test_bad_textgrids(tmp_path):
    (tmp_path / "x.TextGrid").write_text("garbage")
    with pytest.raises(FormatError, match="x.TextGrid: not a readable TextGrid"):
        read_textgrid(tmp_path / "x.TextGrid")
    from praatio import textgrid

    tg = textgrid.Textgrid()
    tg.addTier(textgrid.IntervalTier("words", [(0, 1, "hi")], 0, 1))
    tg.save(str(tmp_path / "w.TextGrid"), format="short_textgrid", includeBlankSpaces=True)
    with pytest.raises(FormatError, match="no 'phones' tier"):
        read_textgrid(tmp_path / "w.TextGrid")
    with pytest.raises(FileAccessError, match="none.TextGrid: cannot read: No such file"):
        read_textgrid(tmp_path / "none.TextGrid")


POCKETSPHINX = SHARED / "external" / "speech" / "pocketsphinx"
REFERENCES = sorted(POCKETSPHINX.glob("*.phone.json")) if POCKETSPHINX.is_dir() else []


def _reference_alignment(path):
    """Phones and words of a pocketsphinx reference alignment, boundaries as start + duration."""
    ref = json.loads(path.read_text())
    words = [w for w in ref["w"] if not w["t"].startswith("<")]
    phones = [(p["b"], p["b"] + p["d"], p["t"]) for w in ref["w"] for p in w["w"]]
    return Alignment(phones, [(w["b"], w["b"] + w["d"], w["t"]) for w in words])


def test_short_pauses_between_speech_go_to_their_neighbours():
    """A pause between two speech phones shorter than the bar is split between them at its middle;
    the first and last phones, pauses beside pauses and longer ones stay; words are untouched."""
    a = Alignment([(0, 0.05, "SIL"), (0.05, 0.3, "AA"), (0.3, 0.36, "SIL"), (0.36, 0.5, "M"), (0.5, 0.8, "SIL"),
                   (0.8, 0.9, "B"), (0.9, 0.95, "SIL"), (0.95, 1.0, "SIL"), (1.0, 1.1, "IY"), (1.1, 1.15, "SIL")],
                  [(0.05, 0.5, "am"), (0.8, 1.1, "be")])
    b = without_short_pauses(a, 0.1)
    assert [(round(p.start, 3), round(p.end, 3), p.label) for p in b.phones] == [
        (0, 0.05, "SIL"), (0.05, 0.33, "AA"), (0.33, 0.5, "M"), (0.5, 0.8, "SIL"), (0.8, 0.9, "B"),
        (0.9, 0.95, "SIL"), (0.95, 1.0, "SIL"), (1.0, 1.1, "IY"), (1.1, 1.15, "SIL")]
    assert b.words == a.words and b.end == a.end
    triples = [(p.start, p.end, p.label) for p in a.phones]
    assert fold_short_pauses(triples, 0.1) == [(p.start, p.end, p.label) for p in b.phones]   # plain triples too
    assert without_short_pauses(a, 0.05) is a and without_short_pauses(a, 0.0) is a     # nothing that short


def test_snap_boundaries_makes_shared_boundaries_one_number():
    t = np.array([3.4400000000000004, 3.44, 0.1, 3.45, 3.4399999999999995])
    snapped = snap_boundaries(t)
    assert snapped[0] == snapped[1] == snapped[4] and snapped[3] == 3.45 and snapped[2] == 0.1


@pytest.mark.skipif(not REFERENCES, reason="../shared/external/speech/pocketsphinx not present")
@pytest.mark.parametrize("path", REFERENCES, ids=lambda p: p.name.split("-")[-1].split(".")[0])
def test_real_alignments_with_rounded_boundaries_write_and_read_back(tmp_path, path):
    a = _reference_alignment(path)
    ends, starts = np.array([p.end for p in a.phones[:-1]]), np.array([p.start for p in a.phones[1:]])
    assert (ends != starts).any() or path.name.endswith("0930.phone.json")  # float rounding is real here
    write_textgrid(a, tmp_path / "a.TextGrid")
    b = read_textgrid(tmp_path / "a.TextGrid")
    assert b.labels == a.labels and [w.label for w in b.words] == [w.label for w in a.words]
    assert np.abs(b.starts - a.starts).max() < 1e-6 and abs(b.end - a.end) < 1e-6


def test_an_empty_textgrid_says_so(tmp_path):
    (tmp_path / "s.TextGrid").write_text("")
    with pytest.raises(FormatError, match=r"s.TextGrid: the file is empty \(0 bytes\)"):
        read_textgrid(tmp_path / "s.TextGrid")
