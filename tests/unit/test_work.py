"""The job-size guard of a sweep: memory (a byte a run and the summary's rows), parts on disk, steps."""

from __future__ import annotations

import pytest

from quadctl.work import (
    MAX_MEMORY,
    RUN_BYTES,
    STREAMED_SUMMARY_BYTES_PER_ROW,
    SUMMARY_BYTES_PER_ROW,
    TooMuchWork,
    check_campaign,
)


def test_a_campaign_is_refused_with_the_numbers_only_past_a_limit() -> None:
    fits = MAX_MEMORY // (RUN_BYTES + SUMMARY_BYTES_PER_ROW)
    check_campaign(fits, fits * 5, parts=fits // 32, free_disk=10**12)
    with pytest.raises(TooMuchWork, match=r"of memory \(16 bytes a run, and 300 a row for its summary\)"):
        check_campaign(fits + 1, 5)
    streamed = MAX_MEMORY // (RUN_BYTES + STREAMED_SUMMARY_BYTES_PER_ROW)
    check_campaign(streamed, 5, summary_row_bytes=STREAMED_SUMMARY_BYTES_PER_ROW)
    with pytest.raises(TooMuchWork, match=r"2.53e\+08 runs needs about 4 GiB of memory \(16 bytes a run, and 1 a row"):
        check_campaign(streamed + 1, 5, summary_row_bytes=STREAMED_SUMMARY_BYTES_PER_ROW)
    with pytest.raises(TooMuchWork, match=r"in 3.12e\+04 result parts needs about 0.644 GiB of disk, more than the "
                                          r"0.0931 GiB free"):
        check_campaign(10**6, 5 * 10**6, parts=31250, free_disk=10**8)
    check_campaign(10**6, 5 * 10**6, parts=31250, free_disk=10**9)
    check_campaign(10**8, 10**13, allow_large=True, parts=10**7, free_disk=0)
