"""The transcript as a pocketsphinx phone grammar, for recognizing phones as audio arrives.

Every phone of the transcript is a dictionary "word" tagged with its word's index (``AE@3``),
chained word after word through every pronunciation, with optional silence at word boundaries,
so the decoder's partial hypothesis is already a phone segmentation (the offline aligner's
second, state-level pass cannot run incrementally). Each utterance searches the words not yet
spoken and may end at any word boundary.
"""

from __future__ import annotations

from dam.phones.arpabet import SIL

__all__ = ["PhoneGrammar"]


class PhoneGrammar:
    """The phone-words of ``words`` added to ``decoder``, and one finite-state grammar per utterance.

    Parameters
    ----------
    decoder : pocketsphinx.Decoder
        Holding every word's pronunciations (``word``, ``word(2)``, ... as in CMUdict).
    words : list of str
        The transcript, normalized.

    Attributes
    ----------
    prons : list of list of list of str
        Each word's pronunciations, in the dictionary's order.
    """

    def __init__(self, decoder, words: list[str]):
        self.decoder, self.words, self.active = decoder, words, False
        self.prons = [self._prons(w) for w in words]
        names = sorted({f"{p}@{i}" for i, prs in enumerate(self.prons) for pr in prs for p in pr})
        for k, name in enumerate(names):
            decoder.add_word(name, name.split("@")[0], k == len(names) - 1)

    def _prons(self, word: str) -> list[list[str]]:
        out, k = [], 1
        while (p := self.decoder.lookup_word(word if k == 1 else f"{word}({k})")) is not None:
            out.append(p.split())
            k += 1
        return out

    def activate(self, first: int) -> None:
        """Search the words ``first..`` (each boundary may end the utterance)."""
        arcs, cur, n = [], 0, 0
        bounds = [0]
        for i in range(first, len(self.words)):
            n += 1
            end = n
            for pr in self.prons[i]:
                s = cur
                for k, ph in enumerate(pr):
                    if k == len(pr) - 1:
                        t = end
                    else:
                        n += 1
                        t = n
                    arcs.append((s, t, 1.0, f"{ph}@{i}"))
                    s = t
            bounds.append(end)
            cur = end
        final = n + 1
        arcs += [(b, b, 0.5, "<sil>") for b in bounds] + [(b, b, 0.1, "[NOISE]") for b in bounds]
        arcs += [(b, final, 1.0) for b in bounds[1:]]  # null arcs: an utterance may end after any word
        fsg = self.decoder.create_fsg("transcript", 0, final, arcs)
        if self.active:
            self.decoder.activate_search("phones")     # the previous utterance's grammar goes
            self.decoder.remove_search("transcript")
        self.decoder.add_fsg("transcript", fsg)
        self.decoder.activate_search("transcript")
        self.active = True

    def expected(self, hypothesis, count: int) -> tuple:
        """The next ``count`` phones after ``hypothesis`` (``(start, end, label, word)`` ending in a
        phone of word ``word``): the rest of that word, by the pronunciation its phones so far
        begin, then the words after it (their first pronunciations), then ``SIL``: the speaker stops
        after the last word (anticipated, the mouth closes into it as offline; bench_live.py:
        streamed mouthPucker against offline 0.866 -> 0.902 at 150 ms, benchmarks/RESULTS.md)."""
        word = hypothesis[-1][3]
        said = []
        for *_, label, w in reversed(hypothesis):
            if w != word:
                break
            said.insert(0, label)
        prons = [pr for pr in self.prons[word] if pr[:len(said)] == said] or [said]
        ahead = list(prons[0][len(said):])
        for w in range(word + 1, len(self.words)):
            if len(ahead) >= count:
                break
            ahead += self.prons[w][0]
        else:
            ahead.append(SIL)
        return tuple(ahead[:count])
