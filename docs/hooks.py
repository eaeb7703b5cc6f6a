"""MkDocs hook: the figures of `stiffarm reproduce` on the "Reproducing the paper" page.

They are drawn by the code being documented, not committed: from ``$STIFFARM_FIGURES`` when
set (CI passes the folder its quick-start command just wrote), otherwise by running
``stiffarm.reproduce`` once into a temporary folder. They are served as
``figures/reproduce/<name>.png``.
"""

import os
import pathlib
import tempfile

from mkdocs.structure.files import File

_made: dict = {}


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
