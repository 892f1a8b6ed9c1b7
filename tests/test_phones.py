import pytest

from crossmap.errors import FileAccessError, FormatError
from dam.errors import DamError, LexiconError
from dam.phones.arpabet import ARPABET, PHONE_CLASS, PHONES, SIL, VISEME_CLASS, normalize_phone, split_stress
from dam.phones.lexicon import Lexicon


def test_phone_set():
    assert len(ARPABET) == 39 and PHONES[-1] == SIL
    assert set(PHONE_CLASS) == set(PHONES) == set(VISEME_CLASS)


def test_normalize_phone():
    assert normalize_phone("eh1") == "EH"
    for s in ("", "sil", "sp", "spn", "SIL"):
        assert normalize_phone(s) == SIL
    with pytest.raises(DamError, match="unknown phone label 'QQ'"):
        normalize_phone("QQ")
    assert split_stress("AH0") == ("AH", 0) and split_stress("T") == ("T", None)


def test_lexicon_reports_every_missing_word(tmp_path):
    lex = Lexicon()
    assert lex.pronounce("measure") == ["M", "EH1", "ZH", "ER0"]
    with pytest.raises(LexiconError, match="blorft, zorblax") as e:
        lex.words_to_phones(["the", "zorblax", "blorft", "zorblax"])
    assert e.value.words == ["blorft", "zorblax"]
    user = tmp_path / "user.dict"
    user.write_text("# my words\nzorblax Z AO1 R B L AE2 K S\n")
    assert Lexicon(user).pronounce("Zorblax") == ["Z", "AO1", "R", "B", "L", "AE2", "K", "S"]
    user.write_text("zorblax Z QQ\n")
    with pytest.raises(FormatError, match="user.dict: line 1: unknown phone label 'QQ'"):
        Lexicon(user)


def test_missing_or_binary_lexicon_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileAccessError, match="nope.dict: cannot read: No such file"):
        Lexicon(tmp_path / "nope.dict")
    (tmp_path / "bin.dict").write_bytes(b"\xff\xfe\x00junk")
    with pytest.raises(FormatError, match="bin.dict: not a UTF-8 text lexicon"):
        Lexicon(tmp_path / "bin.dict")
