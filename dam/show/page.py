"""The demo's web page: pictures, tables, a movie, links to the files, and ``.glb`` files playing in
a real WebGL viewer (model-viewer, from npm), all working offline from ``file://``.

Browsers refuse ``fetch`` and module scripts on ``file://`` pages, so the page loads the viewer as
a classic script copied beside it (model-viewer's UMD build, which bundles three.js) and the models
as ``data:`` URIs defined by a classic script (``model.js``); images, the movie and the recording
are plain relative links, which ``file://`` allows.

With a recording (``Section.audio``) the viewers play in sync with it: the recording's own clock
drives every viewer's animation (``currentTime`` set from the audio element's at every frame,
after a seek and on pause), so sound and picture start, pause and seek together; one button plays
and pauses. The movie keeps its sound and its controls.
"""

from __future__ import annotations

import base64
import html
import json
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from crossmap.io.atomic import atomic_file

from dam.errors import DamError

__all__ = ["Section", "write_page", "find_model_viewer", "MODEL_VIEWER_ENV", "MODEL_VIEWER_JS"]

MODEL_VIEWER_ENV = "CROSSMAP_MODEL_VIEWER"
#: Where ``make demo`` / ``make test`` install model-viewer (npm), relative to the repository.
MODEL_VIEWER_JS = Path(".tools/node_modules/@google/model-viewer/dist/model-viewer-umd.min.js")


@dataclass
class Section:
    """One block of the page.

    Attributes
    ----------
    title, text : str
        ``text`` is plain text (escaped); blank lines separate paragraphs.
    images : list of str
        Paths relative to the page.
    table : (header, rows), optional
    links : list of (label, relative path)
    video : str or list of str, optional
        Relative paths of ``.mp4`` (H.264, with their sound) or ``.gif`` movies, side by side.
    model : str or list of str, optional
        The ids of the page's WebGL viewers to place here, side by side (``write_page``'s
        ``model`` names them; ``"viewer"`` for a single model).
    captions : list of str, optional
        One line under each viewer.
    audio : str, optional
        Relative path of a recording: an audio element and a play button that drive every viewer.
    """

    title: str
    text: str = ""
    images: list = field(default_factory=list)
    table: tuple | None = None
    links: list = field(default_factory=list)
    video: str | list | None = None
    model: str | list | None = None
    captions: list = field(default_factory=list)
    audio: str | None = None

    @property
    def viewers(self) -> list[str]:
        return _listed(self.model)

    @property
    def videos(self) -> list[str]:
        return _listed(self.video)


def _listed(value) -> list:
    return [] if value is None else [value] if isinstance(value, str) else list(value)


def find_model_viewer(path: str | os.PathLike | None = None) -> Path:
    """The model-viewer UMD script: ``path``, else ``$CROSSMAP_MODEL_VIEWER``, else
    ``.tools/...`` under the current folder (where the Makefile installs it)."""
    candidates = [Path(p) for p in (path, os.environ.get(MODEL_VIEWER_ENV)) if p] + [MODEL_VIEWER_JS]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise DamError(f"model-viewer not found ({', '.join(map(str, candidates))}); install it with "
                   f"`npm install --prefix .tools @google/model-viewer` (make demo does) or set {MODEL_VIEWER_ENV}")


def _paragraphs(text: str) -> str:
    return "".join(f"<p>{html.escape(p.strip())}</p>\n" for p in text.split("\n\n") if p.strip())


def _table(header: Sequence, rows: Sequence[Sequence]) -> str:
    def cell(tag, v):
        return f"<{tag}>{html.escape(f'{v:.4g}' if isinstance(v, float) else str(v))}</{tag}>"
    head = "".join(cell("th", h) for h in header)
    body = "".join("<tr>" + "".join(cell("td", v) for v in row) + "</tr>\n" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>\n{body}</tbody></table>\n"


def _viewer(viewer_id: str, caption: str, synced: bool) -> str:
    # synced: no autoplay, the recording's clock moves the animation (see the module docstring)
    play = "" if synced else " autoplay"
    return (f'<figure class="viewer"><model-viewer id="{html.escape(viewer_id)}" camera-controls{play} '
            'interaction-prompt="none" shadow-intensity="0.6" exposure="1.1" alt="the character speaking">'
            f'</model-viewer><figcaption>{html.escape(caption)}</figcaption></figure>\n')


def _section(s: Section, synced: bool) -> str:
    out = [f"<section><h2>{html.escape(s.title)}</h2>\n", _paragraphs(s.text)]
    if s.viewers:
        captions = list(s.captions) + [""] * (len(s.viewers) - len(s.captions))
        out.append('<div class="viewers">' + "".join(_viewer(v, c, synced) for v, c in zip(s.viewers, captions))
                   + "</div>\n")
    if s.audio:
        out.append(f'<p class="player"><button id="play" type="button">play</button> '
                   f'<audio id="voice" controls preload="auto" src="{html.escape(s.audio)}"></audio></p>\n')
    if s.videos:
        out.append('<div class="movies">' + "".join(
            f'<img class="movie" src="{html.escape(v)}" alt="movie">' if v.lower().endswith(".gif") else
            f'<video controls playsinline preload="metadata" src="{html.escape(v)}"></video>' for v in s.videos)
            + "</div>\n")
    out += [f'<a href="{html.escape(p)}"><img src="{html.escape(p)}" alt="{html.escape(Path(p).stem)}"></a>\n'
            for p in s.images]
    if s.table:
        out.append(_table(*s.table))
    if s.links:
        out.append("<ul>" + "".join(f'<li><a href="{html.escape(p)}">{html.escape(label)}</a></li>'
                                    for label, p in s.links) + "</ul>\n")
    out.append("</section>\n")
    return "".join(out)


_STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #ddd; }
img { max-width: 100%; margin: 0.5em 0; border: 1px solid #eee; }
video, .movie { max-width: 100%; min-width: 0; display: block; margin: 0.5em 0; }
.movies { display: flex; gap: 0.5em; } .movies > * { flex: 1; }
.viewers { display: flex; gap: 0.5em; } .viewer { flex: 1; margin: 0; }
model-viewer { width: 100%; height: 480px; background: #f3f3f3; }
figcaption { text-align: center; font-size: 0.9em; color: #555; } .player audio { vertical-align: middle; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { border: 1px solid #ccc; padding: 0.25em 0.6em; }
th { background: #f6f6f6; } td { text-align: right; } td:first-child { text-align: left; }
"""


#: drives every viewer's animation from the recording's clock (the ids are the page's own)
_SYNC = """<script>
(() => {
  const voice = document.getElementById("voice"), button = document.getElementById("play");
  const viewers = Array.from(document.querySelectorAll("model-viewer"));
  // past its last key an animation holds its last pose (at its duration a looping clip wraps round to 0)
  const follow = () => {
    for (const v of viewers) if (v.loaded && v.animationName) v.currentTime = Math.min(voice.currentTime, v.duration - 1e-3);
  };
  for (const v of viewers) v.addEventListener("load", () => {
    v.animationName = v.availableAnimations[0];   // paused: it moves only when told the time
    v.updateComplete.then(follow);
  });
  const tick = () => { follow(); if (!voice.paused) requestAnimationFrame(tick); };
  voice.addEventListener("play", () => { button.textContent = "pause"; tick(); });
  voice.addEventListener("pause", () => { button.textContent = "play"; follow(); });
  for (const e of ["seeked", "seeking", "timeupdate", "ended"]) voice.addEventListener(e, follow);
  button.addEventListener("click", () => { if (voice.paused) voice.play(); else voice.pause(); });
})();
</script>"""


def write_page(folder: str | os.PathLike, *, title: str, intro: str, sections: Sequence[Section],
               model=None, viewer_js: str | os.PathLike | None = None) -> Path:
    """Write ``folder/index.html`` (and, with models, ``model.js`` and the viewer script).

    Parameters
    ----------
    folder : an existing folder holding the files the sections link to
    title, intro : str
    sections : the page's blocks, in order; they place the viewers (``Section.model``) and at most
        one recording (``Section.audio``), which then drives every viewer
    model : path of a ``.glb`` (the viewer ``"viewer"``), or {viewer id: path of a .glb}
    viewer_js : model-viewer's UMD script (see :func:`find_model_viewer`)

    Returns
    -------
    Path of ``index.html``.
    """
    folder = Path(folder)
    models = {} if model is None else dict(model) if isinstance(model, Mapping) else {"viewer": model}
    placed = [v for s in sections for v in s.viewers]
    if sorted(placed) != sorted(models):
        if models and not placed:
            raise DamError("write_page got a model but no section places the viewer (Section.model)")
        raise DamError(f"the sections place the viewers {placed or 'none'} but the models are for "
                       f"{sorted(models) or 'none'}: each model needs one viewer")
    recordings = [s.audio for s in sections if s.audio]
    if len(recordings) > 1:
        raise DamError(f"one recording drives the viewers, got {len(recordings)}: {', '.join(recordings)}")
    head = [f"<title>{html.escape(title)}</title>", f"<style>{_STYLE}</style>"]
    tail = []
    if models:
        viewer = find_model_viewer(viewer_js)
        with atomic_file(folder / "model-viewer.min.js", "wb") as f, open(viewer, "rb") as src:
            shutil.copyfileobj(src, f)
        data = {v: "data:model/gltf-binary;base64," + base64.b64encode(Path(p).read_bytes()).decode("ascii")
                for v, p in models.items()}
        with atomic_file(folder / "model.js", "w") as f:
            f.write(f"window.DEMO_MODELS = {json.dumps(data)};\n")
        head += ['<script src="model-viewer.min.js"></script>', '<script src="model.js"></script>']
        tail.append('<script>for (const [id, uri] of Object.entries(window.DEMO_MODELS)) '
                    'document.getElementById(id).src = uri;</script>')
    if recordings:
        tail.append(_SYNC)
    body = "".join(_section(s, synced=bool(recordings)) for s in sections)
    page = ("<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n" + "\n".join(head) +
            f"\n</head><body>\n<h1>{html.escape(title)}</h1>\n{_paragraphs(intro)}{body}" + "\n".join(tail) +
            "\n</body></html>\n")
    with atomic_file(folder / "index.html", "w") as f:
        f.write(page)
    return folder / "index.html"
