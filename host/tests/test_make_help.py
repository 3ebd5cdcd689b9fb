"""`make help` lists every target a user may run: each .PHONY target of the Makefile and
its mk/*.mk fragments, but for internal ones (FORCE, the *-elf builds that others run)."""
from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from conftest import HOST

REPO = HOST.parent


@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
def test_make_help_names_every_phony_target() -> None:
    r = subprocess.run(["make", "-s", "--no-print-directory", "help"], cwd=REPO,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    listed = {m.group(1) for m in re.finditer(r"^make (\S+)", r.stdout, re.M)}
    listed |= {m.group(1) for m in re.finditer(r"; make (\S+)", r.stdout)}
    phony = set()
    for mk in [REPO / "Makefile", *sorted((REPO / "mk").glob("*.mk"))]:
        for line in mk.read_text().splitlines():
            if line.startswith(".PHONY:"):
                phony.update(line.split(":", 1)[1].split())
    user_facing = {t for t in phony if t != "FORCE" and not t.endswith("-elf")}
    assert user_facing, "no .PHONY targets found"
    assert sorted(user_facing - listed) == []
