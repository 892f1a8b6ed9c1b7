import pytest

from dam.speech.transcript import Token, normalize_transcript, number_words


def words(text, known=None):
    return normalize_transcript(text, known).words


def test_bad_input():
    with pytest.raises(TypeError, match="text must be a str"):
        normalize_transcript(b"hello")
    with pytest.raises(ValueError, match="non-negative"):
        number_words(-1)


def test_empty_and_punctuation_only():
    assert words("") == [] and words(" ... !?") == []


def test_case_punctuation_accents_quotes():
    assert words("Don’t say “Café,” John’s DOG!") == ["don't", "say", "cafe", "john's", "dog"]
    assert words("'Quoted' words—and dashes") == ["quoted", "words", "and", "dashes"]


@pytest.mark.parametrize("n, spoken", [
    (0, "zero"), (7, "seven"), (10, "ten"), (13, "thirteen"), (40, "forty"), (42, "forty two"),
    (100, "one hundred"), (101, "one hundred one"), (999, "nine hundred ninety nine"),
    (1000, "one thousand"), (1234567, "one million two hundred thirty four thousand five hundred sixty seven"),
])
def test_cardinals(n, spoken):
    assert " ".join(number_words(n)) == spoken


@pytest.mark.parametrize("token, spoken", [
    ("10", "ten"), ("1999", "nineteen ninety nine"), ("1900", "nineteen hundred"), ("1905", "nineteen oh five"),
    ("2000", "two thousand"), ("2005", "two thousand five"), ("2024", "twenty twenty four"),
    ("1,000,000", "one million"), ("3.5", "three point five"), ("0.25", "zero point two five"),
    ("1st", "first"), ("2nd", "second"), ("3rd", "third"), ("12th", "twelfth"), ("21st", "twenty first"),
    ("40th", "fortieth"), ("100th", "one hundredth"), ("1990s", "nineteen nineties"),
    ("$10", "ten dollars"), ("$1", "one dollar"), ("50%", "fifty percent"), ("-7", "minus seven"),
])
def test_numbers(token, spoken):
    assert " ".join(words(token)) == spoken


def test_numbers_in_a_sentence_and_next_to_letters():
    assert words("Mr. Dashwood paid $10 in 1999.") == \
        "mister dashwood paid ten dollars in nineteen ninety nine".split()
    assert words("mp3 & 3D") == ["mp", "three", "and", "three", "d"]


def test_hyphens_split_unless_known():
    assert words("twenty-one well-known") == ["twenty", "one", "well", "known"]
    assert words("an x-ray, uh-huh", known=lambda w: w in {"x-ray", "uh-huh"}) == ["an", "x-ray", "uh-huh"]


def test_noise_tokens_are_dropped_and_listed():
    t = normalize_transcript("[laughter] so <VOCNOISE> {NOISE} it [adif] <sil> was ((mumbled)) [noise - door]")
    assert t.words == ["so", "it", "was"]
    assert t.noise == ("[laughter]", "<VOCNOISE>", "{NOISE}", "[adif]", "<sil>", "((mumbled))", "[noise - door]")


def test_bracketed_hesitations_are_optional_words():
    t = normalize_transcript("well (um) I [uh] think um so")
    assert t.words == ["well", "um", "i", "uh", "think", "um", "so"]
    assert [tok.optional for tok in t.tokens] == [False, True, False, True, False, False, False]
    assert t.tokens[1] == Token("um", "(um)", optional=True)


def test_bracket_inside_a_word_is_the_unspoken_part():
    assert words("'(be)cause it was") == ["cause", "it", "was"]


def test_tokens_keep_their_original_spelling():
    t = normalize_transcript("Dr. Who paid $5")
    assert [(tok.text, tok.original) for tok in t.tokens] == [
        ("doctor", "Dr."), ("who", "Who"), ("paid", "paid"), ("five", "$5"), ("dollars", "$5")]
