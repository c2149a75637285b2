"""The shipped fixtures are what their script writes, byte for byte."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures"


def test_regenerate_reproduces_the_shipped_fixtures(tmp_path: Path) -> None:
    copy = tmp_path / "fixtures"
    shutil.copytree(FIXTURES, copy)
    for path in (copy / "planar2").iterdir():
        path.unlink()  # the script must write every file, not find it there
    done = subprocess.run([sys.executable, str(copy / "regenerate.py")], capture_output=True,
                          text=True, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    shipped = sorted(p.name for p in (FIXTURES / "planar2").iterdir())
    assert sorted(p.name for p in (copy / "planar2").iterdir()) == shipped
    for name in shipped:
        assert (copy / "planar2" / name).read_bytes() == (
            FIXTURES / "planar2" / name
        ).read_bytes(), name


def test_the_review_picture_is_what_its_script_draws(tmp_path: Path) -> None:
    docs = FIXTURES.parent / "docs"
    out = tmp_path / "review.png"
    done = subprocess.run([sys.executable, str(docs / "render_review.py"), str(out)],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert out.read_bytes() == (docs / "review.png").read_bytes()
