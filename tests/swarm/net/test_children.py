"""The supervisor's stderr relay (swarm/net/children.py): what the children write reaches our
stderr whole, and never runs on from the progress display."""

import os

from swarm.net import children as C


def test_a_childs_line_after_the_progress_display_starts_a_line_of_its_own():
    r, w = os.pipe()
    relay = C.StderrRelay(out_fd=w)
    try:
        for chunk in (b"\rstep 1/9", b"\rstep 2/9", b"WARNING world: waiting\n", b"\rstep 3/9", b"\n",
                      b"WARNING robot 1: gone\n"):
            relay.put(chunk)
        assert relay.close(2.0)
        os.close(w)
        w = -1
        out = b""
        while chunk := os.read(r, 1 << 16):
            out += chunk
    finally:
        if w >= 0:
            os.close(w)
        os.close(r)
    # the child's line is moved below the progress line; an explicit newline is not doubled
    assert out == b"\rstep 1/9\rstep 2/9\nWARNING world: waiting\n\rstep 3/9\nWARNING robot 1: gone\n"
