"""``make demo`` (``dam demo --out out``): the whole pipeline on the bundled data, ending in a web page.

1. **Corpus**: the default virtual-actor corpus (100 takes, seed 0, character tilly, actor face
   ``actor``) in ``OUT/corpus``, reused when one made with the same settings is already there.
2. **Retarget** every take's capture onto the character by the trained route (the most accurate
   of the three): fitted on the training takes' captures and true curves, applied to every take;
   its error against the truth is reported per split.
3. **Train** DAM (the cross-validated parameters; and the defaults with up to three modes per
   phone, whose modes are pictured), Cohen–Massaro and MMM on the *retargeted* curves of the same
   training takes, and score them against the true curves of the test takes; the table says how
   each row was trained.
4. **Synthesize** two held-out sentences with DAM: a test take from its TextGrid, and the
   project's recorded sentence (:func:`dam.examples.recorded_sentence`) aligned by ``dam.speech.aligner``;
   each is exported as ``.anim``, animated ``.glb`` and ``.csv``. The recorded one also plays on
   the realistic ICT-FaceKit face (``meshes/ict``), its curves transferred control for control by
   their ARKit names (:func:`crossmap.io.arkit.transfer`).
5. **Pictures**: Figure 4, a phone's modes, a sentence's dominance, the retarget fit, and a movie
   of each face speaking with the recording's sound.
6. **Page**: ``OUT/index.html`` with all of it and both ``.glb`` playing in model-viewer, driven
   by the recording's clock (one play button: sound and picture start, pause and seek together).

Every file is written atomically, so a failed run leaves whole files only; a re-run reuses the corpus.
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from crossmap.io.atomic import atomic_file

from dam.checks import one_blas_thread
from dam.errors import DamError

__all__ = ["run_demo", "MODES_DAM", "CORPUS_SETTINGS"]

#: The DAM whose modes the demo pictures (and scores beside the default one): the defaults with up
#: to DESIGN.md's three modes per phone and the prior on σ the default DAM chose (so its modes are
#: not cross-validated: the refits that would check them would double the demo's training stage).
MODES_DAM: dict = {"max_modes": 3}
#: What a corpus must have been made with to be reused (besides its number of takes).
CORPUS_SETTINGS = {"seed": 0, "character": "tilly", "actor": "actor", "fps": 60.0, "label_swaps": 0.0}
_LIPS = ("jawOpen", "mouthClose", "mouthPucker", "mouthFunnel")


class _Stages:
    """The progress display: one numbered line per stage on stderr (stdout stays for the summary)."""

    def __init__(self, n: int, enabled: bool):
        self.n, self.enabled, self.i, self.t0 = n, enabled, 0, time.perf_counter()
        self.seconds = {}

    def __call__(self, what: str) -> None:
        self.i += 1
        self._start, self._what = time.perf_counter(), what
        if self.enabled:
            print(f"[{self.i}/{self.n}] {what} ...", file=sys.stderr, flush=True)

    def done(self, key: str, note: str = "") -> None:
        self.seconds[key] = round(time.perf_counter() - self._start, 2)
        if self.enabled:
            print(f"      {note + '; ' if note else ''}{self.seconds[key]:.1f} s", file=sys.stderr, flush=True)


def _corpus_matches(folder: Path, takes: int) -> bool:
    """A corpus in ``folder`` made by this generator with the demo's settings and ``takes`` takes."""
    from crossmap.errors import CrossmapError

    from dam.actor.takes import GENERATOR_VERSION
    from dam.corpus import read_corpus

    try:
        corpus = read_corpus(folder, require=("capture", "curves", "alignment"))
    except (CrossmapError, DamError, OSError):   # missing, incomplete or foreign: make a new one
        return False
    m = corpus.manifest
    return (m.get("generator") == "dam.actor" and m.get("generator_version") == GENERATOR_VERSION
            and len(m.get("takes", [])) == takes and all(m.get(k) == v for k, v in CORPUS_SETTINGS.items()))


def _rmse(curves, truths) -> float:
    err = np.concatenate([(c.select(t.controls).values - t.values).ravel() for c, t in zip(curves, truths)])
    return float(np.sqrt(np.mean(err ** 2)))


def _merge(*comparisons):
    """One Comparison of methods fitted on different training sets but scored on the same test takes."""
    from dam.evaluate.compare import Comparison

    parts = {}
    for attr in ("estimators", "scores", "predictions", "fit_seconds"):
        parts[attr] = {m: v for c in comparisons for m, v in getattr(c, attr).items()}
    order = [m for m in ("dam", "dam_modes", "cohen_massaro", "mmm") if m in parts["scores"]]
    parts = {a: {m: d[m] for m in order} for a, d in parts.items()}
    return Comparison(**parts, truth=comparisons[0].truth, test=comparisons[0].test)


def _modes_phone(model) -> str:
    """The phone to show the modes of: most modes, then most occurrences (a bilabial on a tie)."""
    from dam.phones.arpabet import BILABIALS

    return max(model.phones, key=lambda p: (model.n_modes[model.phones.index(p)], p in BILABIALS,
                                            model.counts[model.phones.index(p)]))


def _export(curves, rig, stem: Path) -> dict:
    import crossmap
    from crossmap.io import curves_options

    files = {}
    for suffix in (".anim", ".glb", ".csv"):
        path = stem.with_suffix(suffix)
        crossmap.save(curves, path, **curves_options(path, rig=rig))
        files[suffix[1:]] = path
    return files


def _driven(rig, controls):
    """``rig`` with only the ``controls`` (names): the morph targets an animation of them moves."""
    from crossmap.core.rig import Rig

    keep = [rig.index(n) for n in controls]
    return Rig(rig.V, rig.F, rig.B[keep], [rig.controls[k] for k in keep], ranges=rig.ranges[keep],
               regions=rig.regions, sites=rig.sites, units=rig.units)


@one_blas_thread
def run_demo(out, *, corpus=None, takes: int = 100, progress: bool = True, cm_takes: int | None = None,
             cm_max_nfev: int | None = None, dam_params: dict | None = None, modes_params: dict | None = None,
             audio=None, transcript: str | None = None, movie_seconds: float = 5.0,
             movie_size: tuple[int, int] = (640, 480), panel: tuple[int, int] = (560, 440),
             viewer_js=None) -> dict:
    """Run the whole pipeline and write ``out/index.html`` (see the module docstring).

    Parameters
    ----------
    out : output folder (created; its files are replaced)
    corpus : corpus folder to use; default ``out/corpus``, made (or reused when it matches) there.
        A given folder that exists is used as it is.
    takes : takes of a corpus it makes (80% train, 20% test)
    progress : a line per stage and progress bars on stderr
    cm_takes : training takes for Cohen–Massaro, the first of the split (default: all of them, as
        every other method; fewer make a quicker demo whose table says so)
    cm_max_nfev : function evaluations per control for Cohen–Massaro's least squares (default:
        :class:`~dam.baselines.cohen_massaro.CohenMassaro`'s)
    dam_params : parameters of the DAM that synthesizes (default: none, the DAM's defaults, which
        choose their complexity from the training takes)
    modes_params : parameters of the DAM whose modes are pictured (default :data:`MODES_DAM`, with
        the synthesizing DAM's prior on σ)
    audio, transcript : the recorded sentence (default the dashwood fixture and its ``.txt``)
    movie_seconds : length of the movie (the start of the recorded sentence)
    movie_size, panel : pixels of the movie and of one panel of the retarget picture
    viewer_js : model-viewer's script (default: :func:`dam.show.page.find_model_viewer`)

    Returns
    -------
    dict: ``page`` (path of index.html), ``files``, the retarget errors, the comparison, the
    stage times; also written to ``out/summary.json``.
    """
    import crossmap
    from crossmap.characters import load_character
    from crossmap.characters.ictface import ICT_NAME
    from crossmap.io.arkit import transfer
    from crossmap.mapper.estimator import CrossMapper
    from crossmap.progress import track
    from crossmap.retarget.report import chosen_frames
    from crossmap.viz import animate, render_fit

    from dam.actor.takes import write_corpus
    from dam.speech.aligner import align, read_transcript
    from dam.phones.alignment import write_textgrid
    from dam.baselines.cohen_massaro import CohenMassaro
    from dam.baselines.mmm import MMM
    from dam.corpus import read_corpus
    from dam.evaluate.compare import compare
    from dam.examples import recorded_sentence
    from dam.model.dam import DAM
    from dam.model.file import save_model
    from dam.show.page import find_model_viewer
    from dam.show.plots import plot_dominance, plot_modes

    out = Path(out)
    if int(takes) != takes or takes < 5:
        raise DamError(f"takes must be an integer >= 5 (a test split needs one), got {takes!r}")
    if cm_takes is not None and not (int(cm_takes) == cm_takes and cm_takes >= 1):
        raise DamError(f"cm_takes must be a positive integer, got {cm_takes!r}")
    if audio is None:
        audio, transcript = recorded_sentence()
    audio = Path(audio)
    if transcript is None:
        transcript = read_transcript(audio.with_suffix(".txt"))
    transcript = " ".join(transcript.split())
    viewer_js = find_model_viewer(viewer_js)          # fail before the long work, not after it
    out.mkdir(parents=True, exist_ok=True)
    for sub in ("retarget", "models", "synth", "pictures"):
        (out / sub).mkdir(exist_ok=True)
    stage = _Stages(7, progress)
    character, actor = CORPUS_SETTINGS["character"], CORPUS_SETTINGS["actor"]
    rig = load_character(character)

    # 1. corpus
    made_here = corpus is None or not Path(corpus).exists()
    corpus_dir = out / "corpus" if corpus is None else Path(corpus)
    stage(f"virtual-actor corpus in {corpus_dir}")
    if made_here and not _corpus_matches(corpus_dir, takes):
        write_corpus(corpus_dir, n_takes=takes, seed=CORPUS_SETTINGS["seed"], character=rig,
                     actor=load_character(actor), character_name=character, actor_name=actor,
                     fps=CORPUS_SETTINGS["fps"], label_swaps=CORPUS_SETTINGS["label_swaps"], progress=progress)
        how = "made"
    else:
        how = "reused"
    c = read_corpus(corpus_dir, require=("capture", "curves", "alignment"))
    if c.manifest.get("character", character) != character:     # a given corpus of another character
        character = c.manifest["character"]
        rig = load_character(character)
    train, test = c.split("train"), c.split("test")
    stage.done("corpus", f"{how}: {len(train)} train, {len(test)} test takes")

    # 2. retarget
    stage(f"retargeting {len(train) + len(test)} captures onto {character} (trained route)")
    truth = {t.id: t.curves for t in train + test}
    alignment = {t.id: t.alignment for t in train + test}
    captures = {t.id: t.capture for t in track(train + test, desc="reading captures", unit="take",
                                                enabled=progress)}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mapper = CrossMapper(rig=rig, route="trained").fit([captures[t.id] for t in train],
                                                           [truth[t.id] for t in train])
    unsolved = sorted({str(w.message) for w in caught})
    crossmap.save(mapper, out / "retarget" / "mapper.npz")
    results = {}
    for t in track(train + test, desc="retarget", unit="take", enabled=progress):
        results[t.id] = mapper.retarget(captures[t.id])
        crossmap.save(results[t.id].curves, out / "retarget" / f"{t.id}.csv")
    retarget = {split: _rmse([results[t.id].curves for t in takes_], [truth[t.id] for t in takes_])
                for split, takes_ in (("train", train), ("test", test))}
    stage.done("retarget", f"weight RMSE against the truth: train {retarget['train']:.4f}, "
                           f"test {retarget['test']:.4f}")

    # 3. train and compare
    cm_takes = len(train) if cm_takes is None else min(int(cm_takes), len(train))
    cm_params = {} if cm_max_nfev is None else {"max_nfev": int(cm_max_nfev)}
    stage(f"training two DAMs and MMM on {len(train)} retargeted takes, Cohen-Massaro on "
          f"{cm_takes}; scoring on {len(test)} held-out takes")
    train_pairs = [(alignment[t.id], results[t.id].curves.select(rig.controls)) for t in train]
    test_pairs = [(alignment[t.id], truth[t.id]) for t in test]
    params = {} if dam_params is None else dict(dam_params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # unseen-phone and convergence notes: the table says how it went
        main = compare(train_pairs, test_pairs, methods={"dam": DAM(**params), "mmm": MMM()}, rig=rig,
                       progress=progress)
        chosen = main.estimators["dam"].model_.settings["sigma_prior"]
        modes_params = {**MODES_DAM, "sigma_prior": chosen} if modes_params is None else dict(modes_params)
        modes = compare(train_pairs, test_pairs, methods={"dam_modes": DAM(**modes_params)}, rig=rig,
                        progress=progress)
        cm = compare(train_pairs[:cm_takes], test_pairs, methods={"cohen_massaro": CohenMassaro(**cm_params)},
                     rig=rig, progress=progress)
    comparison = _merge(main, modes, cm)
    dam = comparison.estimators["dam"]
    for name, est in comparison.estimators.items():
        save_model(est, out / "models" / f"{name}.npz")
    stage.done("train", "; ".join(f"{m} NRMSE {s.mean()['nrmse']:.3f}" for m, s in comparison.scores.items()))

    # 4. synthesize and export
    stage("synthesizing a held-out sentence from its TextGrid and one from audio (pocketsphinx)")
    held = test[0]
    spoken = align(audio, transcript)
    fps = truth[held.id].fps
    synth = {"heldout": (dam.predict(alignment[held.id], fps, rig=rig), alignment[held.id]),
             "recorded": (dam.predict(spoken, fps, rig=rig), spoken)}
    files = {}
    for name, (curves, al) in synth.items():
        files[name] = _export(curves, rig, out / "synth" / name)
        write_textgrid(al, out / "synth" / f"{name}.TextGrid")
        files[name]["TextGrid"] = out / "synth" / f"{name}.TextGrid"
    # the realistic face speaks the same curves, control for control by their ARKit names
    face = load_character(ICT_NAME)
    on_face = transfer(synth["recorded"][0], face.controls)
    face = _driven(face, on_face.controls)
    files["recorded_ict"] = _export(on_face, face, out / "synth" / "recorded_ict")
    with atomic_file(out / "synth" / f"recorded{audio.suffix}", "wb") as f:
        f.write(audio.read_bytes())
    stage.done("synth", f"{held.id} ({alignment[held.id].end:.1f} s) and {audio.name} ({spoken.end:.1f} s, "
                        f"{len(spoken)} phones)")

    # 5. pictures
    stage("pictures: Figure 4, modes, dominance, retarget fit")
    pics = out / "pictures"
    shown = ["dam", "cohen_massaro", "mmm"]
    comparison.plot(pics / "figure4.png", take=0, control="jawOpen", methods=shown)
    comparison.plot(pics / "figure4_mouthClose.png", take=0, control="mouthClose", methods=shown)
    with_modes = comparison.estimators["dam_modes"]
    phone = _modes_phone(with_modes.model_)
    phone_modes = int(with_modes.model_.n_modes[with_modes.model_.phones.index(phone)])
    plot_modes(with_modes, phone, pics / "modes.png", controls=[n for n in _LIPS if n in dam.controls_] or None)
    heldout_al = alignment[held.id]
    plot_dominance(dam, heldout_al, pics / "dominance.png", control="jawOpen",
                   span=(0.0, min(heldout_al.end, 2.5)),
                   title=f"dominance on jawOpen, the first 2.5 s of the held-out {held.id}")
    fit = results[held.id]
    render_fit(rig, fit, chosen_frames(fit, rig), pics / "retarget_fit.png", panel=tuple(panel),
               title=f"{held.id}, trained route")
    stage.done("pictures", f"modes of {phone}")

    # 6. movie
    stage(f"movies: the first {movie_seconds:g} s of the recorded sentence on {character} and {ICT_NAME}, with its sound")
    rec = synth["recorded"][0]
    clip = rec.slice(rec.start, rec.start + movie_seconds)
    for movie, who, name in (("movie.mp4", rig, character), ("movie_ict.mp4", face, ICT_NAME)):
        animate(who, transfer(clip, who.controls), out / movie, fps=30.0, size=tuple(movie_size),
                title=f"DAM on {name}, from {audio.name}", audio=audio, offset=clip.start, progress=progress)
    stage.done("movie", f"{clip.duration:.1f} s at 30 fps, each")

    # 7. page
    stage("page")
    facts = dict(corpus=_rel(out, corpus_dir / "manifest.json"), n_markers=len(results[held.id].labels),
                 character=character, n_controls=rig.n_controls, retarget=retarget, unsolved=unsolved,
                 held=held.id, phone=phone, phone_modes=phone_modes, transcript=transcript, audio=audio.name, n_train=len(train),
                 n_test=len(test), cm_takes=cm_takes, cm_params=cm_params, params=params,
                 modes_params=modes_params, face=ICT_NAME)
    page = _write_page(out, comparison, files, facts, viewer_js)
    summary = {"page": str(page), "corpus": str(corpus_dir), "corpus_reused": how == "reused",
               "retarget_rmse": retarget, "comparison": comparison.as_dict(),
               "cohen_massaro": {"train_takes": cm_takes, **cm_params},
               "dam_params": params, "modes_dam_params": modes_params, "modes_phone": phone,
               "files": {k: {s: str(p) for s, p in v.items()} for k, v in files.items()},
               "seconds": stage.seconds}
    with atomic_file(out / "summary.json", "w") as f:
        json.dump(summary, f, indent=1)
    stage.done("page", str(page))
    return summary


def _rel(out: Path, path: Path) -> str:
    return Path(os.path.relpath(path, out)).as_posix()


def _params(params: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in params.items()) or "its default parameters"


def _write_page(out: Path, comparison, files: dict, f: dict, viewer_js) -> Path:
    """index.html: what each stage did, with its pictures, numbers and files."""
    from dam.evaluate.compare import _TITLES
    from dam.show.page import Section, write_page

    titles = {**_TITLES, "dam_modes": "DAM (defaults, modes)"}

    scores = {m: s.mean() for m, s in comparison.scores.items()}
    # how each row was trained, so the table compares like with like or says where it does not
    settings = {"dam": _params(f["params"]), "dam_modes": _params(f["modes_params"]), "mmm": _params({}),
                "cohen_massaro": _params(f["cm_params"])}
    trained = {m: f"{f['cm_takes'] if m == 'cohen_massaro' else f['n_train']} takes; {settings.get(m, '')}"
               for m in scores}
    rows = [[titles.get(m, m), s["nrmse"], s["correlation"], s["peak_error"],
             "-" if s["closure_rate"] is None else f"{100 * s['closure_rate']:.1f}%",
             round(comparison.fit_seconds[m], 1), trained[m]] for m, s in scores.items()]
    if comparison.truth.closure_rate is not None:
        rows.append(["(truth)", "", "", "", f"{100 * comparison.truth.closure_rate:.1f}%", "", ""])
    best = min(scores, key=lambda m: scores[m]["nrmse"])
    others = ", ".join(f"{titles[m]} {scores[m]['nrmse']:.3f}" for m in scores if m != "dam")
    verdict = (f"DAM's mean NRMSE is {scores['dam']['nrmse']:.3f} against {others}: "
               + ("DAM is the most accurate here." if best == "dam" else
                  f"{titles[best]} is more accurate than DAM on this split, by that measure."))
    closures = {m: s["closure_rate"] for m, s in scores.items() if s["closure_rate"] is not None}
    if "dam" in closures:
        verdict += (f" DAM closes the lips on {100 * closures['dam']:.1f}% of the bilabials, "
                    + ", ".join(f"{titles[m]} on {100 * r:.1f}%" for m, r in closures.items() if m != "dam") + ".")
    links = [(f"{label}: {kind}", _rel(out, p)) for label, key in (("held-out sentence", "heldout"),
                                                                   ("recorded sentence", "recorded"),
                                                                   ("recorded sentence on the ICT face", "recorded_ict"))
             for kind, p in files[key].items()]
    links += [("the recording", f"synth/recorded{Path(f['audio']).suffix}"),
              ("trained mapper (crossmap.load)", "retarget/mapper.npz"),
              ("retargeted curves of every take", "retarget/"),
              *[(f"{titles.get(m, m)} model (dam.model.dam.load_model)", f"models/{m}.npz") for m in scores],
              ("summary.json", "summary.json"), ("the corpus", f["corpus"])]
    unsolved = "".join(f" The route notes: {u}." for u in f["unsolved"])
    sections = [
        Section("The characters speaking", f"The recorded sentence “{f['transcript']}” ({f['audio']}), "
                f"aligned to its transcript by pocketsphinx and synthesized by DAM for {f['character']}, the "
                f"stylized character the corpus was made for (left), and the same curves on ICT-FaceKit's "
                f"realistic face (right; meshes/{f['face']}, MIT licence, USC Institute for Creative "
                "Technologies), control for control by their ARKit names (a one-sided control such as "
                "mouthUpperUp_L takes the sideless curve). Press play: the recording's clock drives both "
                "animations, so sound and picture start, pause and seek together; drag a face to turn it. "
                "The files are synth/recorded.glb and synth/recorded_ict.glb: the mesh, its morph targets "
                "and one weights animation.", model=["viewer", "viewer_ict"],
                captions=[f"{f['character']} (stylized)", f"{f['face']} (ICT-FaceKit)"], audio=f"synth/recorded{Path(f['audio']).suffix}"),
        Section("The movies", "The first seconds of the same synthesis on each face, with the recording's "
                "sound, rendered off-screen by crossmap.viz.animate (pyvista, three-point lighting).",
                video=["movie.mp4", "movie_ict.mp4"]),
        Section("1. Retargeting the captures",
                f"Every take's capture (the actor's {f['n_markers']} markers, head motion, noise and gaps) is "
                f"retargeted onto {f['character']}'s {f['n_controls']} controls by the trained route: a "
                f"regression from stabilized marker motion "
                f"to controls, learned from the {f['n_train']} training takes' captures and true curves, "
                f"then the bounded temporal solve. Weight RMSE against the virtual actor's truth: "
                f"{f['retarget']['train']:.4f} on the training takes, {f['retarget']['test']:.4f} on the "
                f"{f['n_test']} held-out takes.{unsolved}\n\nBelow: held-out take {f['held']} at its worst, "
                f"median and most open frames, the character posed by the fit beside the markers coloured "
                f"by how far the fit missed them (mm).",
                images=["pictures/retarget_fit.png"]),
        Section("2. What DAM learned",
                f"DAM is trained on the retargeted curves of the training takes, not on the truth: what a "
                f"studio would have. Each phone has one or more modes, each mode an animeme (a cubic in the "
                f"phone's local time u) per control. The DAM that synthesizes here has "
                f"{_params(f['params'])}: it chooses its complexity from the training takes by "
                f"cross-validation (the shrinkage of its animemes, its prior on the dominance widths, one "
                f"mode per phone unless more lower the held-out error; `dam info out/models/dam.npz` "
                f"prints the choices). To show modes, a second DAM with {_params(f['modes_params'])} is "
                f"trained on the same curves, its modes not cross-validated, and scored in the table below "
                f"(what the modes cost or buy on held-out takes)"
                + (f"; the phone {f['phone']} has the most modes in it ({f['phone_modes']}):" if f["phone_modes"] > 1
                   else f". It found no second mode for any phone on this corpus, so the picture shows "
                        f"{f['phone']}'s one mode:"),
                images=["pictures/modes.png"]),
        Section("Dominance: how neighbouring phones share the mouth",
                "The synthesizing DAM on a held-out sentence. Each phone's dominance reaches past its own "
                "interval (its width σ is learned per phone and control). Normalized, the dominances say "
                "at every instant how much each phone decides the control; the curve is the blend of the "
                "phones' animemes with those weights, which is coarticulation.", images=["pictures/dominance.png"]),
        Section("3. DAM against Cohen-Massaro and MMM",
                f"All the methods learn from the same retargeted training curves"
                + (f" (Cohen-Massaro from the first {f['cm_takes']} of the {f['n_train']} training takes "
                   "only)" if f["cm_takes"] < f["n_train"] else "")
                + f", each as the table's last column says, and are scored against the true curves of the "
                f"{f['n_test']} held-out takes: "
                f"NRMSE and peak error (lower is better), correlation (higher is better), and how often the "
                f"lips close on bilabials (M, B, P). Fit time is CPU seconds.\n\n{verdict}",
                table=(["method", "NRMSE", "corr", "peak err", "closure", "fit s", "trained on"], rows),
                images=["pictures/figure4.png", "pictures/figure4_mouthClose.png"]),
        Section("4. Files", "The synthesized curves, in the formats the tools read: Maya .anim (blendShape "
                "weight curves), the animated glTF .glb, CSV (time and one column per control), and the "
                "alignments as TextGrids.", links=links),
    ]
    intro = ("The whole crossmap + dam pipeline on the virtual actor's corpus: motion capture is retargeted "
             "onto the character's blend-shape controls, Dominated Animeme Models learn lip-sync from those "
             "curves, and new speech (a held-out sentence, and a recording aligned by pocketsphinx) is "
             "synthesized and exported. Made by `make demo` (`dam demo --out out`).")
    return write_page(out, title="crossmap + dam: from capture to lip-sync", intro=intro, sections=sections,
                      model={"viewer": files["recorded"]["glb"], "viewer_ict": files["recorded_ict"]["glb"]},
                      viewer_js=viewer_js)
