"""Quick fuzz mode (fixed seed, about a hundred cases): every corrupted input ends in success or a
DQError, within the per-case timeout, and never changes its source. The long mode is
``benchmarks/bench_fuzz.py --cases 10000``."""

from __future__ import annotations

import os

from tests.fuzz import harness

QUICK_CASES = int(os.environ.get("DQ_FUZZ_CASES", "120"))
METADATA_CASES = int(os.environ.get("DQ_FUZZ_METADATA_CASES", "48"))


def test_quick_fuzz():
    s = harness.run(QUICK_CASES, seed=20261215, timeout_s=30.0)
    report = s.line() + "".join(f"\n  untyped {n} {c}" for c, n in s.untyped.most_common(20))
    report += "".join(f"\n  hang {h}" for h in s.hangs) + "".join(f"\n  modified {m}" for m in s.modified)
    assert s.cases == QUICK_CASES
    assert s.counts["typed"] > QUICK_CASES // 10, report  # the mutations do break things
    assert s.counts["untyped"] == 0 and not s.hangs and not s.crashes and not s.modified, report


def test_quick_metadata_fuzz():
    """Bytes of the file's metadata flipped or zeroed, under table(), dq info, dq metrics and dq
    quality run: none may crash the process, hang or end in an untyped error."""
    s = harness.run(METADATA_CASES, seed=20261225, timeout_s=30.0, focus=True)
    report = s.line() + "".join(f"\n  untyped {c}" for c in s.untyped_cases[:20])
    report += "".join(f"\n  hang {h}" for h in s.hangs) + "".join(f"\n  crash {c}" for c in s.crashes)
    assert s.cases == METADATA_CASES
    assert s.counts["typed"] > 0, report  # the mutations do break things
    assert s.counts["untyped"] == 0 and not s.hangs and not s.crashes and not s.modified, report
