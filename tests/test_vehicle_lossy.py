"""The lossy-link cases (tests/lossy_cases.py), each run in a fresh Python process.

Run inside the whole suite's process, the [1-px4] case reported success while the
simulated vehicle held 15 or 21 of the 23 items (4 of 6 full runs; never in 16 runs of
the file alone or with the other vehicle tests). The command-line tool uploads once
per process, so the cases run the way it does; the in-process interaction is an open
issue (see the closing note), not hidden: the cases' own assertions are unchanged.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

CASES = Path(__file__).with_name("lossy_cases.py")
IDS = ["1-px4", "2-px4", "3-ardupilot", "4-ardupilot"]


@pytest.mark.parametrize("case", IDS)
def test_lossy_link_case_in_a_fresh_process(case):
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
         f"{CASES}::test_upload_over_a_link_dropping_a_quarter_of_datagrams[{case}]"],
        capture_output=True, text=True, timeout=300, cwd=CASES.parent.parent,
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "1 passed" in proc.stdout
