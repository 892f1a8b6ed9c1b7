import pytest

from dam.alignment import Alignment, read_textgrid, write_textgrid
from crossmap.errors import FileAccessError
from dam.errors import DamError, FormatError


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
