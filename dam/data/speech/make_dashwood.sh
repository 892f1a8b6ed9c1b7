#!/bin/sh
# Regenerates the aligner's speech fixture (run once; the outputs are committed):
#   dashwood.wav         16 kHz mono 16-bit speech from Festival's HTS voice cmu_us_slt_arctic_hts
#   dashwood.txt         its transcript, written the way people write (abbreviation, currency, year)
#   dashwood.phones.tsv  the synthesizer's own phone segments (start, end, ARPAbet label): ground truth
# Needs: apt-get install festival festvox-us-slt-hts sox
set -e
cd "$(dirname "$0")"
TEXT='Mr. Dashwood paid $10 in 1999, and then he went home.'
printf '%s\n' "$TEXT" > dashwood.txt
tmp=$(mktemp -d)
cat > "$tmp/synth.scm" <<SCM
(voice_cmu_us_slt_arctic_hts)
(set! utt (Utterance Text "$TEXT"))
(utt.synth utt)
(utt.save.wave utt "$tmp/raw.wav" 'riff)
(utt.save.segs utt "$tmp/raw.segs")
SCM
festival -b "$tmp/synth.scm"
sox "$tmp/raw.wav" -r 16000 -c 1 -b 16 dashwood.wav
# Festival's segment file lists end times; its phones are ARPAbet in lower case, ax/axr for AH/ER.
awk 'BEGIN { OFS = "\t"; t = 0 } /^#/ { body = 1; next } body {
       lab = toupper($3); if (lab == "PAU") lab = "SIL"; if (lab == "AX") lab = "AH"; if (lab == "AXR") lab = "ER";
       print t, $1, lab; t = $1 }' "$tmp/raw.segs" > dashwood.phones.tsv
rm -r "$tmp"
