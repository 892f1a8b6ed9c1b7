"""Recordings to phones: :mod:`~dam.speech.audio` (any soundfile format to 16 kHz mono),
:mod:`~dam.speech.transcript` (real transcripts normalized to words), :mod:`~dam.speech.aligner`
(pocketsphinx forced alignment, or recognition without a transcript) and :mod:`~dam.speech.batch`
(a folder of recordings, as ``dam align-batch``)."""
