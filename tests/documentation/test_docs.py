"""The README and the documentation pages: their Python examples run, the quoted error message
is the library's, the README's quick-start commands are the ones CI runs, every page is in
the site's navigation, and the site's hook turns the docstrings' roles into links."""

import importlib.util
import pathlib
import re

import numpy as np
import pytest
import stiffarm

ROOT = pathlib.Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()
PAGES = ROOT / "docs" / "pages"


def _run_python_blocks(text: str, name: str) -> dict:
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    namespace: dict = {}  # shared: later blocks of a page continue its tour
    for block in blocks:
        exec(compile(block, name, "exec"), namespace)
    return namespace


def test_readme_example_runs():
    namespace = _run_python_blocks(README, "README.md")
    assert namespace["pose"].position.shape == (66, 3)
    assert namespace["jac"].position_by_stiffness.shape == (3, 3, 6)
    assert namespace["run"].status == "converged"
    # Position and stiffness: the range exceeds the bounds' own ratio (a common factor's), and
    # the controller met its stiffness target with the tip held.
    assert namespace["span"].factor > 2.0 / 0.05
    shaped = namespace["shaped"]
    assert shaped.success and shaped.error.max() < 0.01 and shaped.stiffness_error[-1] < 0.01


def test_readme_example_is_the_home_page_s():
    blocks = re.findall(r"```python\n(.*?)```", README, flags=re.S)
    assert blocks and blocks[0] in (PAGES / "index.md").read_text()
    assert len(blocks[0].strip().splitlines()) <= 12


PAGE_NAMES = sorted(p.name for p in PAGES.glob("*.md"))


@pytest.mark.parametrize("page", PAGE_NAMES)
def test_page_examples_run(page):
    text = (PAGES / page).read_text()
    namespace = _run_python_blocks(text, page)
    if page == "getting-started.md":
        assert namespace["pose"].position.shape == (66, 3)
        assert namespace["table"].shape[0] == 66
    if page == "shaping.md":
        run, span = namespace["run"], namespace["span"]
        assert run.status == "converged" and run.error.max() < 0.05
        assert run.stiffness_error[-1] < 0.01 and span.factor > 40
    if page == "gradients.md":
        assert namespace["jac"].position_by_stiffness.shape == (3, 3, 6)
        assert namespace["M"].shape == namespace["S"].shape == (3, 2, 6)


def test_every_page_is_in_the_navigation_and_links_resolve():
    config = (ROOT / "docs" / "mkdocs.yml").read_text()
    listed = re.findall(r"^  - [^:]+: ([\w.-]+\.md)$", config, flags=re.M)
    assert sorted(listed) == PAGE_NAMES
    for page in PAGE_NAMES:
        for target in re.findall(r"\]\(([\w-]+\.md)(?:#[\w-]+)?\)", (PAGES / page).read_text()):
            assert (PAGES / target).is_file(), f"{page} links to a missing {target}"
    for target in re.findall(r"\]\((docs/pages/[\w-]+\.md)\)", README):
        assert (ROOT / target).is_file(), target


def test_quoted_error_message_is_real():
    arm = stiffarm.Arm(
        n_segments=3, n_springs=6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0
    )
    k = np.array(
        [
            [1.62, 1.60, 1.60, 0.58, 0.52, 0.52],
            [2.08, 1.83, 2.35, 1.94, 2.19, 1.86],
            [1.02, 1.37, 1.41, 1.42, 1.41, 1.27],
        ]
    )
    try:
        arm.forward(k, [40.0, 20.0], model=stiffarm.Model.paper())
    except ValueError as error:
        assert str(error) in (PAGES / "getting-started.md").read_text()
    else:  # pragma: no cover
        raise AssertionError("expected ValueError")


def test_ci_runs_the_readme_test_command():
    commands = re.findall(r"```bash\n(.*?)\n```", README, flags=re.S)
    main_job = commands[0].strip()
    assert main_job == (
        'python3 -m pip install ".[plot]" && python3 -m stiffarm reproduce --out stiffarm-figures'
    )
    assert "stiffarm reproduce" in (ROOT / ".ci" / "run").read_text()
    install_and_test = commands[1].strip()
    assert install_and_test == 'python3 -m pip install ".[test]" && python3 -m pytest'
    assert install_and_test in (ROOT / ".ci" / "run").read_text()


def test_demo_prints_the_fig3_sweep():
    from stiffarm.__main__ import demo

    text = demo()
    rows = [line.split() for line in text.splitlines() if re.match(r"\s+\d+\.\d\d\s", line)]
    assert len(rows) == 11 and rows[0][0] == "31.00" and rows[-1][0] == "11.00"
    assert rows[-1][-1] == "yes" and rows[0][-1] == "no"


def _docs_hooks():
    # By path, as MkDocs loads it (docs/ is no package); it needs no MkDocs to import.
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _heading(identifier: str) -> str:
    return f'<h3 id="{identifier}" class="doc doc-heading">{identifier}</h3>'


def test_docstring_roles_link_to_the_documented_objects_or_stay_code():
    page = (
        _heading("stiffarm.Arm")
        + "<p>See :meth:<code>forward</code>.</p>"
        + _heading("stiffarm.Arm.forward")
        + "<p>:class:<code>Pose</code>, :meth:<code>Arm.frames</code>, :meth:<code>frames()</code>,"
        + " :class:<code>~stiffarm.Arm</code>, :func:<code>stiffarm.calibrate</code>,"
        + " :py:func:<code>the fit &lt;calibrate&gt;</code>, :data:<code>SIGMA_RANGE</code>,"
        + " :meth:<code>!frames</code></p>"
        + _heading("stiffarm.Arm.frames")
        + _heading("stiffarm.Pose")
        + _heading("stiffarm.calibrate")
        + "<p>:meth:<code>forward</code> and :class:<code>Pose</code></p>"
    )
    html, linked, unresolved = _docs_hooks().link_roles(page)

    def ref(identifier: str, title: str) -> str:
        return f'<autoref identifier="{identifier}"><code>{title}</code></autoref>'

    assert f"<p>See {ref('stiffarm.Arm.forward', 'forward')}.</p>" in html  # the class's member
    assert ref("stiffarm.Pose", "Pose") in html  # from the method outwards, to the package
    assert ref("stiffarm.Arm.frames", "Arm.frames") in html
    assert ref("stiffarm.Arm.frames", "frames") in html  # a sibling method, "()" dropped
    assert ref("stiffarm.Arm", "Arm") in html  # "~": the last name shown
    assert ref("stiffarm.calibrate", "stiffarm.calibrate") in html  # a full path
    assert ref("stiffarm.calibrate", "the fit") in html  # an explicit title
    # Documented nowhere on the page, or "!": code without the role. A function's docstring
    # does not see another class's members.
    assert "<code>SIGMA_RANGE</code>" in html and "<p><code>forward</code> and " in html
    assert unresolved == ["SIGMA_RANGE", "!frames", "forward"]
    assert len(linked) == 8 and not re.search(r":\w+:<code>", html)


def test_every_docstring_role_is_one_the_hook_links():
    roles = set()
    for source in (ROOT / "python" / "stiffarm").glob("*.py"):
        roles.update(re.findall(r":(?:py:)?(\w+):`", source.read_text()))
    assert roles and roles <= set(_docs_hooks().ROLES), roles
