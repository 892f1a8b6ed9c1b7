"""The demo's web page: pictures, tables, a movie, links to the files, and the ``.glb`` playing in a
real WebGL viewer (model-viewer, from npm), all working offline from ``file://``.

Browsers refuse ``fetch`` and module scripts on ``file://`` pages, so the page loads the viewer as
a classic script copied beside it (model-viewer's UMD build, which bundles three.js) and the model
as a ``data:`` URI defined by a classic script (``model.js``); images and the movie are plain
relative links, which ``file://`` allows.
"""

from __future__ import annotations

import base64
import html
import os
import shutil
from collections.abc import Sequence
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
    video : str, optional
        Relative path of an ``.mp4`` (H.264) or ``.gif``.
    model : str, optional
        ``"viewer"`` places the page's WebGL viewer in this section.
    """

    title: str
    text: str = ""
    images: list = field(default_factory=list)
    table: tuple | None = None
    links: list = field(default_factory=list)
    video: str | None = None
    model: str | None = None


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


def _section(s: Section) -> str:
    out = [f"<section><h2>{html.escape(s.title)}</h2>\n", _paragraphs(s.text)]
    if s.model:
        out.append('<model-viewer id="viewer" camera-controls autoplay interaction-prompt="none" '
                   'shadow-intensity="0.6" exposure="1.1" alt="the character speaking"></model-viewer>\n')
    if s.video:
        kind = "gif" if s.video.lower().endswith(".gif") else "mp4"
        out.append(f'<img class="movie" src="{html.escape(s.video)}" alt="movie">\n' if kind == "gif" else
                   f'<video controls loop muted autoplay playsinline src="{html.escape(s.video)}"></video>\n')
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
video, .movie { max-width: 100%; display: block; margin: 0.5em 0; }
model-viewer { width: 100%; height: 480px; background: #f3f3f3; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { border: 1px solid #ccc; padding: 0.25em 0.6em; }
th { background: #f6f6f6; } td { text-align: right; } td:first-child { text-align: left; }
"""


def write_page(folder: str | os.PathLike, *, title: str, intro: str, sections: Sequence[Section],
               model: str | os.PathLike | None = None, viewer_js: str | os.PathLike | None = None) -> Path:
    """Write ``folder/index.html`` (and, with a ``model`` .glb, ``model.js`` and the viewer script).

    Parameters
    ----------
    folder : an existing folder holding the files the sections link to
    title, intro : str
    sections : the page's blocks, in order; one may hold the viewer (``Section.model``)
    model : path of a ``.glb`` to show in the viewer
    viewer_js : model-viewer's UMD script (see :func:`find_model_viewer`)

    Returns
    -------
    Path of ``index.html``.
    """
    folder = Path(folder)
    head = [f"<title>{html.escape(title)}</title>", f"<style>{_STYLE}</style>"]
    tail = []
    if model is not None:
        if not any(s.model for s in sections):
            raise DamError("write_page got a model but no section places the viewer (Section.model)")
        viewer = find_model_viewer(viewer_js)
        with atomic_file(folder / "model-viewer.min.js", "wb") as f, open(viewer, "rb") as src:
            shutil.copyfileobj(src, f)
        data = base64.b64encode(Path(model).read_bytes()).decode("ascii")
        with atomic_file(folder / "model.js", "w") as f:
            f.write(f'window.DEMO_MODEL = "data:model/gltf-binary;base64,{data}";\n')
        head += ['<script src="model-viewer.min.js"></script>', '<script src="model.js"></script>']
        tail.append('<script>document.getElementById("viewer").src = window.DEMO_MODEL;</script>')
    body = "".join(_section(s) for s in sections)
    page = ("<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n" + "\n".join(head) +
            f"\n</head><body>\n<h1>{html.escape(title)}</h1>\n{_paragraphs(intro)}{body}" + "\n".join(tail) +
            "\n</body></html>\n")
    with atomic_file(folder / "index.html", "w") as f:
        f.write(page)
    return folder / "index.html"
