"""The agent's control logic, pure: mode machine, formation generator, LQR, repulsion.

``AgentController.step(now, measurement, neighbours)`` returns the control input
and the state to publish; the clock ``now`` [s] is passed in, nothing is read
from the network or the system here.  agent/node.py is the zenoh adapter that
feeds it; the in-process simulator feeds it too.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import msgspec

from uavswarm.agent.config import AgentConfig
from uavswarm.agent.profile_watch import ProfileWatch
from uavswarm.core.control_kernels import (
    bounded_phase_step,
    integrates,
    norm_xy,
    ramped,
    waiting_rate,
)
from uavswarm.core.formation import Formation, Shape, expected_spacing, joining_phase, map_phase, wrap
from uavswarm.core.lawapi import Heard, extrapolated, max_rate
from uavswarm.core.position_control import (
    DisturbanceObserver,
    PositionController,
    design_lqr,
)
from uavswarm.core.repulsion import total_force
from uavswarm.core.types import AgentMode, AgentState, FormationCommand, Vec3

LOG = logging.getLogger("agent")

FROZEN_GAP = 0.5
"""A gap this long between two ticks means the process was frozen [s]."""
JOIN_WAIT = 0.5
"""How long a (re)joining agent listens for the phases in use before choosing its own [s]."""
JOIN_ALTITUDE = 0.5
"""A robot joining a formation under way leaves its take-off column at this fraction of
the take-off altitude, climbing the rest of the way to its slot."""


def command_order(cmd: FormationCommand) -> tuple[object, ...]:
    """A total order on commands that every agent evaluates alike: the newest epoch
    wins, and two different commands with the same epoch are ordered by content."""
    f = cmd.formation
    return (cmd.epoch, f.shape.value, f.radius, f.alpha, f.target, f.altitude)


class Measurement(msgspec.Struct, frozen=True):
    """The vehicle's measured state, from the world or a motion-capture system."""

    t: float
    """Measurement time [s, the source's clock]."""
    pos: Vec3
    vel: Vec3
    airborne: bool
    """False while the vehicle rests on the ground or its autopilot has taken over."""


class Neighbour(msgspec.Struct, frozen=True):
    """A neighbour as last heard over the radio."""

    state: AgentState
    heard_at: float
    """Local clock time of reception [s]."""


class StepOutput(msgspec.Struct, frozen=True):
    u: tuple[float, float, float, float] | None
    """U = [phi, theta, psi, T] for the vehicle, or None while landed (send nothing)."""
    state: AgentState | None
    """The state to publish, or None before the first measurement."""
    done: bool = False
    """True once a requested landing has completed."""


@dataclass
class AgentController:
    config: AgentConfig
    mode: AgentMode = AgentMode.LANDED
    command: FormationCommand | None = None
    phase: float | None = None
    _controller: PositionController = field(init=False)
    _last_now: float | None = None
    _hold_xy: tuple[float, float] | None = None
    _z_ref: float = 0.0
    _land_requested: bool = False
    _join_deadline: float | None = None
    _rejoin: bool = False
    """True when entering a formation already under way (restart, late join, after a
    freeze or a failure), False when the command that starts it arrives while hovering."""
    _last_ref: Vec3 = (0.0, 0.0, 0.0)
    _phase_rate: float = 0.0
    """d(phi_vi)/dt applied at the last tick [rad/s], published with the phase."""
    _watch: ProfileWatch = field(init=False)
    _law_faults: set[str] = field(default_factory=set)
    """What of the law has failed (raised or said no number), each logged once."""

    def __post_init__(self) -> None:
        observer = None if self.config.observer is None else DisturbanceObserver(self.config.observer)
        v = self.config.vehicle
        self._controller = PositionController(design_lqr(self.config.lqr, v), vehicle=v, observer=observer)
        self._watch = ProfileWatch(v, self.config.max_altitude_excess)

    @property
    def fault(self) -> str | None:
        """Why the vehicle does not fly as the agent's profile says, or None."""
        return self._watch.fault

    # Inputs ------------------------------------------------------------------

    def offer_command(self, cmd: FormationCommand) -> bool:
        """Adopt ``cmd`` if it is newer than the one applied; True if adopted."""
        current = self.command
        if cmd is current:  # each state heard carries it: one object (the codec caches commands)
            return False
        if current is not None and (
            cmd.epoch < current.epoch
            or (
                cmd.epoch == current.epoch
                and (cmd == current or command_order(cmd) <= command_order(current))
            )
        ):
            return False
        self.command = cmd
        return True

    def request_landing(self) -> None:
        self._land_requested = True

    # The tick ----------------------------------------------------------------

    def step(
        self, now: float, measurement: Measurement | None, neighbours: Mapping[int, Neighbour]
    ) -> StepOutput:
        """One control tick at local time ``now`` [s]."""
        if self._last_now is not None and now - self._last_now > FROZEN_GAP:
            # This process was frozen (SIGSTOP, a long stall): its phase is stale
            # and its neighbours have re-spaced without it. Rejoin.
            self._leave_formation_slot(now)
        dt = 0.0 if self._last_now is None else max(0.0, min(0.1, now - self._last_now))
        self._last_now = now
        if measurement is None:
            return StepOutput(u=None, state=None, done=self._land_requested and self.mode is AgentMode.LANDED)
        states = [(i, n.state) for i, n in neighbours.items()]  # read once: compiled, a generic getattr
        for _, s in states:
            if (cmd := s.command) is not None:
                self.offer_command(cmd)
        self._advance_mode(now, measurement)
        self._watch.lift_off(now, measurement, taking_off=self.mode is AgentMode.TAKING_OFF)
        # The phases heard, with their ages: a state's phase is the one after its
        # sender's step at t, held from t + one control period (dt); t and
        # measurement.t are both on the measurement source's clock.
        heard = tuple(
            Heard(i, s.phase, s.phase_rate, measurement.t - s.t - dt)
            for i, s in states
            if s.mode is AgentMode.IN_FORMATION
        )
        if self.mode is AgentMode.IN_FORMATION and self.phase is None:
            # A joining robot takes a free slot among the phases read at this tick,
            # so that latency does not show a neighbour where it was.
            peers = [(h.id, extrapolated(h.phase, h.rate, h.age)) for h in heard]
            self._pick_phase(now, measurement, peers, states)
        if self.mode is AgentMode.IN_FORMATION and self.phase is not None:
            self._step_phase(dt, heard, measurement)
        ref = self._reference(dt, measurement)
        self._last_ref = ref
        u = None if self.mode is AgentMode.LANDED else self._control(dt, measurement, ref, states)
        state = AgentState(
            id=self.config.id,
            t=measurement.t,
            pos=measurement.pos,
            vel=measurement.vel,
            phase=self.phase if self.phase is not None else self._bearing(measurement),
            mode=self.mode,
            ref=ref,
            command=self.command,
            neighbours=tuple(sorted(neighbours)),
            phase_rate=self._phase_rate if self.mode is AgentMode.IN_FORMATION else 0.0,
        )
        done = self._land_requested and self.mode is AgentMode.LANDED
        return StepOutput(u=u, state=state, done=done)

    # Internals ---------------------------------------------------------------

    def _leave_formation_slot(self, now: float) -> None:
        self.phase = None
        self._phase_rate = 0.0
        self._rejoin = True
        self._join_deadline = now + JOIN_WAIT
        self._hold_xy = None  # hold where the vehicle is while listening

    def _pick_phase(
        self,
        now: float,
        m: Measurement,
        peers: list[tuple[int, float]],
        states: Sequence[tuple[int, AgentState]],
    ) -> None:
        """Choose the phase with which to (re)join: see ``joining_phase``.

        Waits up to JOIN_WAIT for the peers in formation to be heard, holding
        position meanwhile, so that a rejoining robot does not take a slot
        already taken.
        """
        if not peers and self._join_deadline is not None and now < self._join_deadline:
            return
        assert self.command is not None
        if self._rejoin:
            fixed = self._fixed_phase(self.command.formation)
            self.phase = joining_phase(self._bearing(m), [p for _, p in peers], fixed)
        else:
            # The formation starts now, for everyone: the law's start phase (the
            # paper's is the bearing from the target), near ties with the hovering
            # robots it hears broken alike by all of them.
            hovering = [
                (i, (s.pos[0], s.pos[1]))
                for i, s in states
                if s.mode in (AgentMode.HOVERING, AgentMode.IN_FORMATION)
            ]
            law, formation = self.config.law, self.command.formation
            try:
                start = float(law.start_phase(formation, self.config.id, (m.pos[0], m.pos[1]), hovering))
                problem = None if math.isfinite(start) else f"gave {start}"
            except Exception as exc:
                problem = f"raised {exc!r}"
            if problem is not None:
                self._law_fault("start_phase", problem, "the bearing from the target")
                start = self._bearing(m)
            self.phase = wrap(start)
        self._join_deadline = None

    def _fixed_phase(self, formation: Formation) -> float | None:
        """The law's fixed node of ``formation``; the paper's (pi, or None on a circle)
        when the law raises or says no finite number."""
        try:
            fixed = self.config.law.fixed_phase(formation)
        except Exception as exc:
            problem = f"raised {exc!r}"
        else:
            if fixed is None or math.isfinite(fixed):
                return fixed
            problem = f"gave {fixed}"
        paper = None if formation.shape is Shape.CIRCLE else math.pi
        self._law_fault("fixed_phase", problem, f"{paper}")
        return paper

    def _law_fault(self, what: str, problem: str, instead: str) -> None:
        """The law's ``what`` failed and the agent goes on with ``instead``: a fault of the
        law never flies the vehicle on no number, nor ends the agent.  Logged once each."""
        if what not in self._law_faults:
            self._law_faults.add(what)
            LOG.error("the law %s: its %s %s; going on with %s", self.config.law.name, what, problem, instead)

    def _control(
        self, dt: float, m: Measurement, ref: Vec3, states: Sequence[tuple[int, AgentState]]
    ) -> tuple[float, float, float, float]:
        """The input U for reference ``ref``: eq. (9) with the repulsion of eqs. (18)-(22)."""
        spacing = lam = None
        if self.mode is AgentMode.IN_FORMATION and self.phase is not None:
            refs = [s.ref for _, s in states if s.mode is AgentMode.IN_FORMATION]
            spacing = min((norm_xy(ref[0] - r[0], ref[1] - r[1]) for r in refs), default=None)
            if refs and self.command is not None:
                lam = expected_spacing(self.command.formation, len(refs) + 1)
        rep = total_force(
            m.pos,
            m.vel,
            ((s.pos, s.vel) for _, s in states),
            self.config.repulsion,
            self.config.repulsion.influence(
                spacing,
                lam,
                norm_xy(m.pos[0] - ref[0], m.pos[1] - ref[1]),
                norm_xy(m.vel[0], m.vel[1]),
            ),
        )
        if self._watch.climbs_away(m, ref):
            self.mode = AgentMode.LANDING
            self.phase = None
            self._phase_rate = 0.0
            self._hold_xy = (m.pos[0], m.pos[1])
            self._z_ref = m.pos[2]
        u = self._controller.update(
            m.pos,
            m.vel,
            ref,
            (0.0, 0.0, 0.0),
            dt,
            repulsion=rep,
            integrate=m.airborne
            and integrates(
                m.pos[0] - ref[0], m.pos[1] - ref[1], m.pos[2] - ref[2], self.config.integrate_within
            ),
            max_error_xy=self.config.max_tracking_error,
            measured_at=m.t if m.airborne else None,
        )
        return self._watch.thrust(u, m.vel[2], dt)

    def _advance_mode(self, now: float, m: Measurement) -> None:
        """landed -> taking_off -> hovering -> in_formation -> landing -> landed."""
        if self._watch.descent is not None:
            # After an altitude fault: down, and stay there (agent/profile_watch.py).
            if self.mode is AgentMode.LANDING and m.pos[2] < 0.03 and not m.airborne:
                self.mode = AgentMode.LANDED
            return
        if self._land_requested:
            if self.mode is not AgentMode.LANDED and self.mode is not AgentMode.LANDING:
                self.mode = AgentMode.LANDING
                self._hold_xy = (m.pos[0], m.pos[1])
                self._z_ref = m.pos[2]
            if self.mode is AgentMode.LANDING and m.pos[2] < 0.03 and not m.airborne:
                self.mode = AgentMode.LANDED
            return
        if self.mode in (AgentMode.HOVERING, AgentMode.IN_FORMATION) and not m.airborne and m.pos[2] < 0.05:
            # The vehicle is on the ground under us (failed, a failsafe landing, a
            # restarted world): take off again and rejoin.
            self.mode = AgentMode.LANDED
            self._leave_formation_slot(now)
        if self.mode is AgentMode.LANDED:
            self.mode = AgentMode.TAKING_OFF
            self._hold_xy = (m.pos[0], m.pos[1])
            self._z_ref = m.pos[2]
            self._controller.reset()
        elif self.mode is AgentMode.TAKING_OFF and (
            (m.pos[2] > 0.9 * self.config.takeoff_altitude and self._z_ref >= self.config.takeoff_altitude)
            # Joining a formation under way: head for a free slot while still
            # climbing, rather than climb into the robot that may hover right above.
            or (
                self.command is not None
                and m.airborne
                and m.pos[2] > JOIN_ALTITUDE * self.config.takeoff_altitude
            )
        ):
            self.mode = AgentMode.HOVERING
            if self.command is not None:  # a formation under way: join it, listening first
                self._rejoin = True
                self._join_deadline = now + JOIN_WAIT
        if self.mode is AgentMode.HOVERING and self.command is not None:
            self.mode = AgentMode.IN_FORMATION

    def _bearing(self, m: Measurement) -> float:
        tx, ty = self.command.formation.target if self.command is not None else (0.0, 0.0)
        return math.atan2(m.pos[1] - ty, m.pos[0] - tx)

    def _step_phase(self, dt: float, heard: tuple[Heard, ...], m: Measurement) -> None:
        assert self.command is not None and self.phase is not None
        law, formation = self.config.law, self.command.formation
        fixed = self._fixed_phase(formation)
        try:
            rate = float(law.rate(self.config.id, self.phase, heard, fixed))
        except Exception as exc:  # bounded_phase_step holds the phase on nan, bounds inf
            rate = math.nan
            self._law_fault("rate", f"raised {exc!r}", "the phase held")
        else:
            if not math.isfinite(rate):
                self._law_fault("rate", f"gave {rate}", "the phase held, or moved at its bound")
        tx, ty = formation.target
        rate = waiting_rate(
            rate,
            formation.shape.code,
            formation.radius,
            formation.alpha,
            tx,
            ty,
            self.phase,
            math.pi if fixed is None else fixed,
            m.pos[0],
            m.pos[1],
            self.config.waiting_lead,
        )
        limit = max_rate(law, formation)
        self.phase, self._phase_rate = bounded_phase_step(self.phase, rate, limit, dt)

    def _reference(self, dt: float, m: Measurement) -> Vec3:
        target_z = self.config.takeoff_altitude
        formation = self.command.formation if self.command is not None else None
        if self.mode is AgentMode.TAKING_OFF:
            # A vehicle held on the ground (failed) must not see its reference run away.
            self._z_ref = min(self._z_ref, m.pos[2] + 0.3)
        if self.mode is AgentMode.IN_FORMATION and formation is not None and self.phase is not None:
            target_z = formation.altitude
            fixed = self._fixed_phase(formation)
            x, y = map_phase(formation, self.phase, fixed if fixed is not None else math.pi)
        else:
            if self._hold_xy is None:
                self._hold_xy = (m.pos[0], m.pos[1])
            x, y = self._hold_xy
        if self.mode is AgentMode.LANDING:
            target_z = -0.2  # below ground, so that the vehicle settles with low thrust
        elif self.mode is AgentMode.LANDED:
            target_z = m.pos[2]
        self._z_ref = ramped(self._z_ref, target_z, self.config.vertical_speed * dt)
        return x, y, self._z_ref
