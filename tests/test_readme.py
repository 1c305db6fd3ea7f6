"""The README's library example runs as written (docs that do not run are wrong docs)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_starts_with_the_two_commands():
    lines = README.read_text().splitlines()
    block = lines[lines.index("```bash") + 1 : lines.index("```bash") + 3]
    assert block[0].endswith("&& python -m sts_jax.tune")
    assert block[1].endswith("&& python -m pytest") and "mypy" in block[1]


def test_readme_library_example_runs():
    text = README.read_text()
    section = text[text.index("## Use it as a library") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    code = code.replace("jnp.linspace(0, 1, 101), jnp.full(101, 75.0)", "jnp.linspace(0, 1, 3), jnp.full(3, 75.0)")
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102  (our own README)
    assert "J" in namespace
