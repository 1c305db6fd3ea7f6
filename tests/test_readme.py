"""README is the front page: the two commands at the top, a library example that runs as written (docs that do
not run are wrong docs), the same example on the library page, and no relative link to a missing file."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
CI_TEST_LINE = re.compile(r"^python3 -m venv .* && python -m pytest$", re.M)  # what .ci/run greps


def _python_block(text: str, heading: str) -> str:
    section = text[text.index(heading) :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_starts_with_what_it_is_then_the_two_commands():
    lines = README.read_text().splitlines()
    first_block = lines.index("```bash")
    assert lines[0] == "# sts_jax" and "exoskeleton" in " ".join(lines[1:first_block])
    block = lines[first_block + 1 : lines.index("```", first_block + 1)]
    assert len(block) == 2 and first_block < 20, block
    assert block[0] == "python3 -m venv .venv && . .venv/bin/activate && pip install -e . && python -m sts_jax.tune"
    assert CI_TEST_LINE.fullmatch(block[1]) and "-c ci/constraints.txt" in block[1], block[1]
    assert CI_TEST_LINE.findall(README.read_text()) == [block[1]]  # .ci/run takes the first match: this one


def test_readme_is_a_front_page():
    assert len(README.read_text().splitlines()) <= 200


def test_contributing_holds_the_check_line_ci_runs():
    text = (ROOT / "CONTRIBUTING.md").read_text()
    (line,) = re.findall(r"^\. \.venv/bin/activate && .* && mkdocs build --strict$", text, re.M)
    for check in ("mypy", "ruff check .", "ruff format --check .", "mkdocs build --strict"):
        assert f"&& {check}" in line
    assert "CONTRIBUTING.md" in (ROOT / ".ci" / "run").read_text()


def test_every_relative_link_in_readme_points_at_a_file():
    text = README.read_text()
    targets = re.findall(r"\]\(([^)\s]+)\)", text)
    relative = [t.split("#")[0] for t in targets if not re.match(r"[a-z]+:", t) and not t.startswith("#")]
    assert len(relative) > 10
    missing = [t for t in relative if not (ROOT / t).exists()]
    assert not missing, missing


def test_the_library_page_shows_the_readme_example():
    readme = _python_block(README.read_text(), "## Use it as a library")
    page = _python_block((ROOT / "docs" / "guide" / "library.md").read_text(), "# Use it as a library")
    assert readme == page


def test_readme_library_example_runs():
    code = _python_block(README.read_text(), "## Use it as a library")
    assert "sj.Evaluator(" in code  # the configured loop and plant, not a bare rollout of scn.sim
    code = code.replace("jnp.linspace(0, 1, 101), jnp.full(101, 75.0)", "jnp.linspace(0, 1, 3), jnp.full(3, 75.0)")
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102  (our own README)
    assert "J" in namespace
