"""The prose of docs/formation-laws.md: the laws, why the default differs from the paper,
how the study flies and what it measures (a template for ``study_doc.render``)."""

INTRO = """\
# Formation laws: a measured study

Generated on {date} ({machine}; {wall} s of wall time) by

```sh
{command}
```

The numbers of every cell are in [formation-laws.json](formation-laws.json);
`operator study --render-only` re-renders this page from it, and plain
`operator study` runs every law on every cell (about four times as long).

## The laws

The virtual-phase laws of `core/laws.py`, selectable with `uav-agent --law NAME`,
`operator up --law NAME` and `operator sim --law NAME`. All use only what an
agent hears from its radio neighbours; none has a central node. A law from
outside is flown and studied the same way (`--law package.module:Name` or an
entry point of `uavswarm.laws`; [extending.md](extending.md)).

| name | phase dynamics | fixed node (line / sector) | start phase | reference speed bound | heard phases |
|---|---|---|---|---|---|
| `paper` | eq. (13) / (15) as printed: harmonics m = 1..floor(\\|N_i*\\|/2) | pi / pi | bearing | none | as heard |
| `paper-self` | the same, harmonics 1..floor((\\|N_i*\\|+1)/2) (the agent counted) | pi / pi | bearing | none | as heard |
| `ring` | toward the midpoint of the nearest node ahead and behind, k (gap_a - gap_b)/2, k = 1 /s | pi / pi | bearing | none | as heard |
| `ring-unrolled` (default) | as `ring`, k = 12 /s, plus the 2nd to 4th nearest nodes ahead and behind where heard on both sides: k (a_m - b_m)/(2m) | alpha_F + pi/2 / pi | nearest point of the shape | 0.3 m/s | extrapolated to the present |

Every law runs with the same position loop and safety layer (agent/controller.py):
LQR with integral action (eq. 9), the horizontal error the LQR sees bounded to
0.2 m (a far reference is approached at about 0.5 m/s), an observer of the
horizontal acceleration the commands do not explain (wind), low-passed over
0.05 s and fed forward (core/position_control.py, `--gust-observer`), and the repulsion of
eqs. (18)-(21) with its influence distance shrunk to 0.8 times the spacing the
robot's formation is forming (the distance from its reference to the nearest
reference it hears), at least 0.25 m (or 0.8 lambda where the formation's lambda
for the robots it hears is below 0.31 m), so that it is zero in the evenly
spaced formation, and grown while the robot is on its way: by 2 times its
distance from its reference and 0.6 s times its horizontal speed, at most
rho_0 = 1 m (core/repulsion.py, `RepulsionParams.influence`; `uav-agent
--transit-gain`, `--braking-time`). Within that distance, besides eq. (20)'s
damping of the relative velocity (K_rep^v = 0.4 /s), the speed at which a pair
closes in is damped at 1 /s more (`--closing-damping`; 0 gives eq. (20) as
printed). And the reference waits for its robot: a phase rate that would carry
the reference further ahead of the robot, along the shape, than 0.5 m is
scaled down linearly to zero at 1 m (core/control_kernels.py `waiting_rate`,
`--reference-lead`; 0 never waits).

Why the default differs from the paper's law (tests/test_laws.py,
tests/test_closed_loop.py and tests/test_study.py pin the main points):

- The harmonic bound of eq. (13) as printed, floor(\\|N_i*\\|/2), leaves non-even
  equilibria for even N: for four robots that all hear each other it is the
  first harmonic alone, which any balanced set of phases minimises (two
  antipodal pairs, for example), not only even spacing. Counting the agent
  itself (`paper-self`, floor((\\|N_i*\\|+1)/2)) removes them and gives the paper's
  lambda = 1.131 m for N = 4 and 1.386 m for N = 3.
- Under rho_comm = 2 m the printed law's line does not reach even spacing: the
  even line of N = 4 and R = 0.8 m is 3.0 m long, so robots two places apart
  are 2.01 m apart, just out of range; their neighbour sets are not symmetric
  along the line and the even spread of the N + 1 virtual nodes is not an
  equilibrium of eq. (15).
- The ring law keeps the cyclic order of the phases it hears, so neighbouring
  references never cross; its equilibrium is even spacing whatever the graph,
  as long as ring neighbours hear each other, and ring neighbours on the virtual
  circle are physical neighbours in all three shapes.
- The line's fixed node at alpha_F + pi/2 unrolls the circle into the line. With
  the fixed node at pi, the line mapping (16) wraps the phases around pi, so the
  two robots whose phases sit either side of pi get references at opposite ends
  of the line and cross the formation: the closest approaches of a circle ->
  line switch come there, about a second after the switch.
- k = 12 /s. Up to N = 8 the vehicles set the pace and k hardly matters above
  3 /s: N = 6 lines and sectors come within 5 % in under 10 s with the vehicles
  in the loop, where k = 1 /s takes over 15 s. From N = 12 the phases do: the
  gaps even out by consensus around the ring, whose slowest mode decays as k.
  A circle of 32 from the world's start layout comes within 5 % in 24 s at
  k = 12, 28 s at k = 6 and 41 s at k = 3, and no sooner at k = 16-24; k = 12
  takes a quarter to two fifths off k = 6's time for lines and sectors of 64
  from random hover positions. The ring's fastest mode, 2.7 k /s with four
  pairs, keeps forward Euler stable for ticks below 0.06 s, and the disturbed
  cells' 50 ms of radio latency leave every formation settling (below).
- The start phase is the phase whose reference is nearest the robot (the bearing
  for a circle and a sector, the position along the line for a line), so a line
  formed from scattered robots keeps their order along it. Near ties are broken
  alike by every robot: each computes the start phases of the hovering robots it
  hears from their positions, and moves its own away from those closer than a
  quarter of the even gap, by half the shortfall; exact ties (within 1 mrad) are
  ordered by id, the higher id ahead (`separated_start_phase`). Two robots at one
  point along the line, or on one ray from the target, would otherwise head for
  one reference.
- The reference speed bound (0.3 m/s, `uav-agent --reference-speed`): robots that
  start out of each other's radio range see their phases cross (neither hears
  the other), and unbounded phase dynamics sweep references past each other
  faster than the vehicles follow.
- The further pairs (`PhaseLaw.hops` = 4, `--ring-hops`): the nearest pair alone
  spreads an unevenness along a line or a sector like heat along a rod, its
  slowest mode decaying at k (pi / (N + 1))^2 / 2 (5 s at N = 16 and k = 12).
  The m-th nearest node ahead and behind, for m <= 4 and as far as heard on both sides,
  adds k (a_m - b_m) / (2 m), zero in the even ring (so the equilibrium is the
  ring law's) and about 10 times faster for the slow mode where a robot hears
  four robots each way. The pairs stop at the fixed node (a line or a sector is
  a path between its ends), and together they are bounded to
  [-gap_behind / 2, gap_ahead / 2], so that they never drive a robot onto its
  nearest node: unbounded, they push a robot that misses one robot between it
  and the fixed node through the fixed node, and its reference jumps to the
  other end of the line.
- The influence grown in transit (`--transit-gain` 2, `--braking-time` 0.6 s):
  with the influence at 0.8 lambda = 0.18 m in a sector of R = 0.8 m and N = 16
  (lambda = 0.22 m), a robot arriving at 0.3-0.5 m/s beside a settled neighbour
  has 2 cm to brake. Grown by the robot's distance from its slot and its speed,
  the repulsion starts early enough and vanishes when the robot has arrived;
  larger gains (3, or 0.9 s) stall robots short of their slots.
- The closing speed damped (`--closing-damping`, 1 /s): in the disturbed N = 16
  line -> sector transitions (R = 0.8 m), two robots 0.15-0.2 m off their slots
  close in at 0.5-0.6 m/s each. Damping the closing speed within the influence
  brakes them; raising eq. (20)'s K_rep^v brakes them too, but it also resists
  robots sliding past each other and so slows every reconfiguration.
- The gust observer's low-pass at 0.05 s (`--gust-observer`): in that tight
  sector 5 % of the spacing is 11 mm, and gusts push the vehicles by about 6 mm.
  A shorter time constant follows gusts more closely and passes more
  measurement noise: on one hovering vehicle, a 2 s 1 - cos gust of 0.3 m/s^2
  moves it 9.1 mm at 0.1 s, 6.7 mm at 0.05 s and 5.7 mm at 0.03 s (29 mm
  without the observer); with 3 cm/s (1 sigma) of velocity noise its hover
  error is 3.2, 4.1 and 8.0 mm RMS (2.6 mm without; `ObserverParams`,
  tests/test_observer.py). Neither the world nor this simulator adds measurement
  noise: on a real vehicle a noisy velocity estimate needs a longer time
  constant, or the autopilot's own acceleration estimate in its place.
- Heard phases extrapolated to the present (phase + phase_rate x age, at most
  0.3 s): over a late radio two robots whose phases are close each see the other
  on the wrong side and turn back, and the pair locks together. Without latency
  or loss every heard state is fresh and this changes nothing.

The default law is weakest in tight formations under gusts: N = 16 in a sector
of R = 0.8 m has lambda = 0.22 m, 6 cm wider than rho_c. There the spread of the
averaged positions stays within 5 %, but the instantaneous error (max |d -
lambda| / lambda at a sample) hovers near 5 %, and some flights never stay
within 2 % (a "-" in the t2 column below). And a formation whose lambda exceeds
rho_comm cannot be held by any law: neighbours would be out of radio range.

Large swarms (N = 32 and 64, lambda = 1 m, so R = 5.1 m and 10.2 m) showed a
failure the small ones do not, before the reference waited for its robot: at
N = 64 the circle from random hover positions did not settle, one to four
robots running away in each flight. A robot whose reference gets more than
rho_comm ahead of it along the ring (during the fly-out a start phase can sit
up to about 0.3 rad from the robot's bearing, an arc that grows with R: up to
1.45 m at N = 32, 3.2 m at N = 64) hears its neighbours on one side of its
phase only; the ring law then holds its phase rate at the bound, its
reference laps the ring at 0.3 m/s, and the robot, following at that same
speed, never catches up. The wait keeps the reference within 1 m (twice the
0.5 m lead) of the robot, so that it hears a neighbour ahead of its phase as
long as lambda is below rho_comm - 1 m. Measured on the circle at N = 64
(`operator sim --reference-lead`, 8 calm flights per lead, k = 3): 8 of 8
settle at 0.3, 0.4 and 0.5 m (and 6 of 6 disturbed flights at 0.3 and 0.5 m),
2 of 8 at 1 m, and 0 of 4 without the wait (at k = 6 too: from the world's
start layout, `--layout paper`, the spread stays at 23 % without it); at 0.3 m the
paper's scenario with N = 6 takes 15.2 s instead of 13.4 s to form its
sector, at 0.5 m it is unchanged (tests/test_closed_loop.py). The wait slows
nothing while each robot keeps up with its reference. Against the same study
without it (both at k = 3): every flight of N = 64 stays within 2 % of lambda
(its circle's worst spread was 57 %), its lines formed in 100-260 s instead of
240-390 s (t5), and its sectors from random hover positions took up to 8 %
longer; for N <= 16 the verdicts were the same.

The gain k = 12, against the same study at k = 6: the worst t5 of N = 64 is
43 s instead of 61 s for the circle, 124 s instead of 162 s for lines and 130 s
instead of 220 s for sectors from random hover positions; at N = 32, 18 s
instead of 20 s, 51 s instead of 64 s, 45 s instead of 71 s. The lines and
sectors that follow a formed circle (`transitions`) take about as long as before,
and the worst spread of N = 32 and 64 is 1.0 % in both. For N <= 16 the verdicts
are the same (0 of 96 calm cells above 2 %, 0 of 96 disturbed above 5 %, none
below rho_c, the closest approach 0.201 m instead of 0.198 m, the worst
disturbed spread 3.7 % instead of 3.4 %); lines and sectors of 16 at
lambda = 1 m from random hover positions form up to 5 s sooner, and 186 of the
study's 216 cells within a second of before; no cell is more than a second
slower. k = 6 had in turn taken a third to a half off the
times of k = 3 for N = 32 and 64.

## How the study flies

`sim/batchsim.py`: the agents' control law (the kernels the agent process
runs, compiled: `sim/engine.py`) at 100 Hz, the world's nonlinear 6-DoF model at
500 Hz, the radio's range model (rho_comm = {rho_comm} m, X-Y distance), and
neighbours forgotten after 0.3 s unheard. Each flight starts hovering at 0.8 m;
the first command arrives at t = 0. Starts: `transitions` flies the paper's
sequence circle -> line (alpha_F = pi/4) -> sector (alpha_S = 3 pi/2), phases
carried over; `random-<shape>` forms that shape straight away. Both start from
random hover positions (`--layout random`: at least 0.4 m apart in a square of
half-width max(1.5, 0.5 sqrt N) m), a different draw per seed. Sizing:
R = 0.8 m as in the paper, or R chosen per shape so that lambda = 1 m. Each
formation is given 30 s (N <= 6), 45 s (N = 8), 60 s (N = 12, 16), 240 s (N = 32)
or 600 s (N = 64). The large swarms (N = 32, 64) fly at lambda = 1 m only: at
R = 0.8 m their lambda would be below rho_c.

Disturbed cells add 20 % radio loss (per delivery), 50 ms latency, and wind
gusts: 1 - cos pulses of 0.3 m/s^2 peak, 1-3 s long, random direction, about one
every 10 s per vehicle. Take-off, landing and faults are not in this simulator
(`operator up` and the system tests cover them with real processes).

Measures, per formation and flight: `spread` = (max - min adjacent distance) /
lambda of the positions averaged over the last {settle:g} s of the formation (so that
gust jitter does not count as unevenness; the instantaneous spread is in the
JSON); `t5` / `t2` = time after the command from which every adjacent distance
stays within 5 % / 2 % of lambda to the end of the formation (sampled at 20 Hz),
counted only if that is {settle:g} s or more before the end (a flight that came
within the band only in the formation's last {settle:g} s has not been seen to
settle, and has not converged); `min d` = the smallest 3-D
distance between two vehicles at any control tick. Tables give the worst flight
of the cell (max spread, max time, min distance); "-" means some flight did not
stay within the tolerance over the formation's last {settle:g} s or more.
"""
