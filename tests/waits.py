"""How long the tests wait, in one place (a suite that passes idle or busy).

A test waits for one of two reasons, and the two get different limits:

* **A safety net** — the wait only turns a hang into a failure (a subprocess that
  never exits, a rig whose controller died without a STOP). Nothing is proved by
  it, so it is generous: far longer than the work takes on a machine with every core
  busy, and it costs nothing when the work ends sooner (every such wait returns as
  soon as the work is done).
* **The thing tested** — a missed reply, a watchdog, a late datagram. Then what is
  checked must not depend on how fast the machine is: the test makes the event
  certain (the rig drops the reply, or withholds it until the next request) and the
  timeout only bounds how long the test waits for it; where a test needs "a reply
  comes in time" beside "this one does not", the in-time side gets
  :data:`REPLY_TIMEOUT`.

On the development machine an idle loopback exchange takes ~0.1 ms and a host
loading five FMUs ~2 s; with the machine's two cores running six busy processes the
same host took over 5 s (the 5 s rig watchdog of test_portability fired), so the
limits below are 10 to 100 times what a busy machine was seen to need.
"""

from __future__ import annotations

#: Safety net of a subprocess that runs a short piece of work (a host stepping a few
#: FMUs for 60 steps, a CLI command on a small scenario) [s].
SUBPROCESS = 300.0

#: Watchdog of a :class:`~sea_fmu.hil.rig.VirtualRig` whose watchdog is not what the
#: test checks [s]. The rig's session starts at the bridge's HELLO (when the bridge
#: leaves initialisation) and its first step comes only after the host has loaded and
#: initialised every other FMU, so the rig must outlive any pause of its host; it is
#: as long as :data:`SUBPROCESS`, the longest a host may take. A session still ends
#: at once on the bridge's STOP (fmi2Terminate), and the test stops the rig itself
#: if the host died without one.
RIG_WATCHDOG = SUBPROCESS

#: How long a rig waits for its first HELLO where that wait is not tested [s].
RIG_FIRST_HELLO = SUBPROCESS

#: The bridge's (or a BridgeClient's) wait for one reply where a missed reply would
#: change what the test compares [s]: 10 s against ~0.1 ms idle, and within
#: ``sea_fmu.hil.bridge.MAX_TIMEOUT`` (30 s), with the HELLO's ``max_missed`` tries
#: within ``MAX_HELLO_WAIT``.
REPLY_TIMEOUT = 10.0

#: Bound on joining a rig's serving thread after its session ended [s] (returns at
#: once when it has; generous because the thread may need the GIL on a busy host).
JOIN = 60.0

#: The wait for a reply in a test that makes some replies certain not to come (dropped,
#: withheld, never answered) beside others that do come in time [s]. Each certain miss
#: costs this much, so it is shorter than :data:`REPLY_TIMEOUT`, yet 10^4 times an
#: idle loopback exchange: a reply that is sent is never counted as missed.
MISS_TIMEOUT = 1.0

#: A watchdog a test waits to see fire (the controller silent, the rig busy) [s]: longer
#: than any pause of a test's own loop between two requests on a busy machine, and the
#: time the test then waits for it.
WATCHDOG_FIRES = 1.0


def until(condition, limit: float = JOIN, poll: float = 0.01) -> bool:
    """Poll ``condition()`` until it holds or ``limit`` seconds passed; return its value.

    For a test that waits for another thread to do something (a watchdog to fire, a
    datagram to be handled): bounded by time, not by a count of polls, so a busy
    machine's slower threads get the same wall-clock time.
    """
    import time

    end = time.monotonic() + limit
    while not condition():
        if time.monotonic() > end:
            return bool(condition())
        time.sleep(poll)
    return True
