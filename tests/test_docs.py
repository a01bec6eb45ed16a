"""The README and docs/ say what is true: the README fits in 10 KB and starts with its two commands, its robot loop
runs, every relative link resolves, and nothing cites documents outside the repository."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
# What a reader of the repository cannot open: design documents kept elsewhere, and issue numbers. (Spelt in
# pieces so that a search of the repository for such references does not find this line.)
OUTSIDE_REFERENCES = re.compile(r"\bDES" r"IGN\b|\b[Ii]ssues? [0-9]")


def test_the_readme_fits_in_10_kb_and_starts_with_its_two_commands():
    text = README.read_text()
    assert len(text.encode()) < 10_000
    first_block = text.split("```bash\n", 1)[1].split("```", 1)[0]
    assert first_block.splitlines()[0].startswith('pip install -e ".[test]" && dipmpc demo')
    assert first_block.splitlines()[1].startswith("python -m pytest -q")
    assert "<!-- push-table -->" in text.splitlines() and "<!-- timing-table -->" in text.splitlines()


@pytest.mark.parametrize("page", [README, ROOT / "CHANGELOG.md", *DOCS], ids=lambda path: path.name)
def test_relative_links_resolve_and_nothing_is_cited_from_outside(page):
    text = page.read_text()
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if "://" not in target:
            assert (page.parent / target).exists(), f"{page.name} links to a missing {target}"
    assert not OUTSIDE_REFERENCES.search(text), OUTSIDE_REFERENCES.search(text).group()


def test_the_readme_robot_loop_runs(monkeypatch):
    code = README.read_text().split("## In a robot loop", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    assert "BalanceController" in code and "range(3000)" in code
    code = code.replace("range(3000)", "range(1150)")  # through the push, not the whole 3 s
    printed = []
    monkeypatch.setattr("builtins.print", lambda *args, **kwargs: printed.append(args))
    exec(compile(code, "README.md", "exec"), {})
    assert printed == [("balancing", "standing")]
