"""Every Python example in README.md runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def test_readme_has_the_promised_examples() -> None:
    text = "\n".join(BLOCKS)
    needles = ("gym.make(", "gym.make_vec(", "hydroarm.sb3.make_vec_env(", "hydroarm.evaluate(")
    for needle in needles:
        assert needle in text, needle


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_example_runs(
    index: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)  # two cores: more threads only contend
    monkeypatch.chdir(tmp_path)  # examples may save files
    exec(compile(BLOCKS[index], f"README.md block {index}", "exec"), {"__name__": "__readme__"})
    capsys.readouterr()
