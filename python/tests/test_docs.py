"""The manual's Python examples (README.md and docs/, the fenced blocks tagged `python test`)
run as written, in a scratch folder, their episodes scaled down by EAMARL_EXAMPLE_EPISODES (the
text is not edited; the CLI's tests do the same for the `sh test` blocks)."""

import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def tagged():
    out = []
    for f in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        lines = f.read_text().splitlines()
        i = 0
        while i < len(lines):
            if lines[i].rstrip() == "```python test":
                start = j = i + 1
                while not lines[j].startswith("```"):
                    j += 1
                out.append((f"{f.relative_to(ROOT)}:{start}", "\n".join(lines[start:j])))
                i = j
            i += 1
    return out


BLOCKS = tagged()


def test_the_manual_has_tagged_python_examples():
    assert len(BLOCKS) >= 3, BLOCKS


@pytest.mark.parametrize("where, code", BLOCKS, ids=[b[0] for b in BLOCKS])
def test_example_runs_as_written(where, code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("EAMARL_EXAMPLE_EPISODES", "12")
    exec(compile(code, where, "exec"), {"__name__": "__example__"})
