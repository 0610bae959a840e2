"""Which robots each robot can hear, for the in-process simulator at large N (a Verlet list):
its parameters; the compiled engine builds each run's table (sim/engineradio.py).

A robot hears another only within rho_comm in the X-Y plane (core/radio.py) and
forgets it ``timeout`` seconds after the last delivery, so every term of the
control law that involves a pair (phase rates, eq. (13)-(15), repulsion, eqs.
(19)-(21), the nearest heard reference) is exactly zero for a pair that was not
within rho_comm in the last ``timeout`` seconds.  The table keeps, for each
robot, the robots within rho_comm + ``skin`` when it was built, plus those heard
within ``timeout``; it is rebuilt once any vehicle has moved more than skin / 2
since.  Between rebuilds no pair outside the table can come within rho_comm
(each of the two moved at most skin / 2), so every pair that can be linked or
heard is in it, and the simulator over the table gives what it gives over all
pairs, value for value (tests/test_batchsim.py).
"""

from __future__ import annotations

SKIN = 0.5
"""Margin over rho_comm [m]: larger rebuilds less often, but keeps more pairs per robot."""

SPARSE_FROM = 32
"""Smaller swarms always use all pairs (the table's upkeep costs more than it saves there)."""
