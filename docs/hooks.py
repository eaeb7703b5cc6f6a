"""MkDocs hooks: the figures of `stiffarm reproduce`, and links for the docstrings' roles.

Figures: they are drawn by the code being documented, not committed: from
``$STIFFARM_FIGURES`` when set (CI passes the folder its quick-start command just wrote),
otherwise by running ``stiffarm.reproduce`` once into a temporary folder. They are served as
``figures/reproduce/<name>.png``.

Roles: the docstrings cross-reference in Sphinx's style (``:class:`Pose```,
``:meth:`forward```, ``:func:`stiffarm.calibrate```, ...), which Markdown renders as the role's
name followed by code. :func:`link_roles` turns each into a link to the object documented on
the same page, looked up as Python would from the object whose docstring holds it; a name
documented nowhere on the page is left as code, without the role.
"""

import bisect
import html
import logging
import os
import pathlib
import re
import tempfile
from typing import List, Tuple

_made: dict = {}
_log = logging.getLogger("mkdocs.hooks.stiffarm")


def _figures() -> pathlib.Path:
    given = os.environ.get("STIFFARM_FIGURES")
    if given:
        return pathlib.Path(given)
    if "folder" not in _made:
        import stiffarm

        folder = pathlib.Path(tempfile.mkdtemp(prefix="stiffarm-figures-"))
        stiffarm.reproduce(folder, progress=False)
        _made["folder"] = folder
    return _made["folder"]


def on_files(files, config):
    from mkdocs.structure.files import File
    from stiffarm._reproduce import FIGURES

    folder = _figures()
    for name in FIGURES:
        source = folder / name
        if not source.is_file():
            raise FileNotFoundError(f"{source}: run `stiffarm reproduce` into {folder} first")
        uri = f"figures/reproduce/{name}"
        stale = files.get_file_from_path(uri)  # a copy someone drew into docs/pages
        if stale is not None:
            files.remove(stale)
        files.append(File.generated(config, uri, abs_src_path=str(source)))
    return files


#: The Python-domain roles linked (also with Sphinx's ``py:`` prefix).
ROLES = ("class", "meth", "func", "attr", "data", "const", "exc", "mod", "obj")
# A role as Markdown renders it: ``:meth:`forward``` becomes ":meth:<code>forward</code>".
_ROLE = re.compile(rf":(?:py:)?(?:{'|'.join(ROLES)}):<code>(?P<text>[^<]*)</code>")
# The heading mkdocstrings writes for each documented object, its identifier as the id.
_HEADING = re.compile(r"<h[1-6]\s(?=[^>]*\bdoc-heading\b)[^>]*\bid=\"(?P<id>[^\"]+)\"[^>]*>")
# Sphinx's explicit title: ``:meth:`the forward pass <Arm.forward>```.
_TITLED = re.compile(r"(?P<title>.*?)\s*<(?P<target>[^<>]+)>$", flags=re.S)


def _parse(text: str) -> Tuple[str, str, bool]:
    """The title shown, the target and whether to link, from a role's text as Sphinx reads
    it: ``title <target>``, ``~a.b.c`` (shown as ``c``), ``!name`` (not linked), a leading
    ``.`` and a trailing ``()`` ignored."""
    titled = _TITLED.match(text)
    title, target = (titled["title"], titled["target"]) if titled else (None, text)
    target = target.strip()
    link = not target.startswith("!")
    target = target.lstrip("!")
    short = target.startswith("~")
    target = target.lstrip("~").lstrip(".")
    if target.endswith("()"):
        target = target[:-2]
    if title is None:
        title = target.rsplit(".", 1)[-1] if short else target
    return title, target, link


def _candidates(scope: str, target: str) -> List[str]:
    """Where ``target`` may be, innermost first: inside the documented object ``scope`` and
    each object enclosing it (a method's class, its module, the package), then as given."""
    parts = scope.split(".") if scope else []
    found = [".".join(parts[:n] + [target]) for n in range(len(parts), 0, -1)]
    return found + [target]


def link_roles(page_html: str) -> Tuple[str, List[str], List[str]]:
    """``page_html`` with every Sphinx role linked (an ``autoref`` that mkdocs-autorefs turns
    into a link) where its target is documented on the page, else plain code; also the
    identifiers linked and the role texts left unresolved, in order.

    The object whose docstring holds a role is the last documented object whose heading
    precedes it (mkdocstrings writes each docstring right after its heading, before its
    members), and the role's target is looked up from there outwards: ``:meth:`forward```
    in ``stiffarm.Arm.frames`` finds ``stiffarm.Arm.forward``, ``:class:`Arm``` in
    ``stiffarm.plotting.plot_arm`` finds ``stiffarm.Arm``.
    """
    headings = [(match.start(), match["id"]) for match in _HEADING.finditer(page_html)]
    starts = [start for start, _ in headings]
    documented = {identifier for _, identifier in headings}
    linked: List[str] = []
    unresolved: List[str] = []

    def replace(match: "re.Match[str]") -> str:
        text = html.unescape(match["text"])
        title, target, link = _parse(text)
        code = f"<code>{html.escape(title, quote=False)}</code>"
        before = bisect.bisect_right(starts, match.start()) - 1
        scope = headings[before][1] if before >= 0 else ""
        for identifier in _candidates(scope, target) if link else []:
            if identifier in documented:
                linked.append(identifier)
                return f'<autoref identifier="{html.escape(identifier)}">{code}</autoref>'
        unresolved.append(text)
        return code

    return _ROLE.sub(replace, page_html), linked, unresolved


def on_page_content(content, page, config, files):
    rewritten, linked, unresolved = link_roles(content)
    if linked or unresolved:
        _log.info(
            "%s: %d docstring roles linked, %d left as code%s",
            page.file.src_uri,
            len(linked),
            len(unresolved),
            f" ({', '.join(sorted(set(unresolved)))})" if unresolved else "",
        )
    return rewritten
