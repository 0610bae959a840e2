"""Vehicle profiles: the shipped ones, refused files, the LQR per profile, a mixed fleet,
and what an agent does when its profile is not the vehicle it flies."""

from __future__ import annotations

from pathlib import Path

import control
import msgspec
import numpy as np
import pytest

from uavswarm.agent import cli as agent_cli
from uavswarm.agent.config import AgentConfig
from uavswarm.agent.controller import AgentController, Measurement
from uavswarm.agent.profile_watch import TAKEOFF_TIMEOUT
from uavswarm.common import wire
from uavswarm.core.constants import MAX_PROFILE_NAME, G, VehicleParams
from uavswarm.core.position_control import LqrWeights, design_lqr, linear_model
from uavswarm.core.types import AgentMode, VehicleStatus
from uavswarm.core.vehicles import (
    CRAZYFLIE,
    MAMBO,
    NUMBERS,
    PROFILES,
    ProfileError,
    fleet_profiles,
    fleet_summary,
    load_profile,
    profile_sources,
)
from uavswarm.operator import cli as operator_cli
from uavswarm.sim.closedloop import SimSpec, paper_scenario_2, simulate
from uavswarm.world import cli as world_cli
from uavswarm.world.sim import World, WorldConfig

GOOD = {
    "mass": "0.05",
    "jxx": "2e-5",
    "jyy": "2e-5",
    "jzz": "3e-5",
    "max_thrust": "1.0",
    "max_tilt": "0.3",
    "attitude_bandwidth": "20.0",
    "attitude_damping": "0.8",
}


def _profile_file(tmp_path: Path, **changes: str | None) -> Path:
    fields = {**GOOD, **changes}
    text = "".join(f"{k} = {v}\n" for k, v in fields.items() if v is not None)
    path = tmp_path / "quad.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", PROFILES)
def test_shipped_profiles_name_a_source_for_every_value(name: str) -> None:
    assert load_profile(name).name == name
    sources = profile_sources(name)
    assert sorted(sources) == sorted(NUMBERS)
    assert all(len(s) > 10 for s in sources.values())


def test_mambo_is_the_vehicle_of_before() -> None:
    assert (MAMBO.mass, MAMBO.jxx, MAMBO.jyy, MAMBO.jzz) == (0.063, 5.82857e-5, 7.16914e-5, 1.0e-4)
    assert MAMBO.max_thrust == 2.0 * 0.063 * G
    assert (MAMBO.max_tilt, MAMBO.attitude_bandwidth, MAMBO.attitude_damping) == (0.35, 20.0, 0.8)


def test_crazyflie_is_its_identification() -> None:
    assert CRAZYFLIE.mass == 0.027
    assert (CRAZYFLIE.jxx, CRAZYFLIE.jyy, CRAZYFLIE.jzz) == (1.395e-5, 1.436e-5, 2.173e-5)
    assert CRAZYFLIE.max_thrust / CRAZYFLIE.hover_thrust == pytest.approx(2.25)


def test_a_good_file_loads(tmp_path: Path) -> None:
    v = load_profile(str(_profile_file(tmp_path)))
    assert (v.name, v.mass, v.max_thrust) == ("quad", 0.05, 1.0)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"max_thrust": "0.4"}, "max_thrust"),  # below m g = 0.49 N
        ({"jxx": "0.0"}, "jxx"),
        ({"jzz": "-1e-5"}, "jzz"),
        ({"mass": '"heavy"'}, "mass"),
        ({"mass": "true"}, "mass"),
        ({"jyy": None}, "jyy"),
        ({"masss": "0.05"}, "masss"),
        ({"attitude_damping": "0.0"}, "attitude_damping"),
        ({"max_tilt": "2.0"}, "max_tilt"),
        ({"jzz": "1e-4"}, "jzz"),  # no rigid body: jzz > jxx + jyy
        ({"sources": '{ weight = "scales" }'}, "sources.weight"),
        ({"mass": "nan"}, "mass"),
        ({"jxx": "1e-320", "jyy": "1e-320", "jzz": "1e-320"}, r"each must be >= 1e-07 kg m\^2"),
        ({"attitude_bandwidth": "600.0"}, r"attitude_bandwidth must be <= 100.0 rad/s"),
    ],
)
def test_a_bad_file_is_refused_naming_the_field(
    tmp_path: Path, changes: dict[str, str | None], field: str
) -> None:
    path = _profile_file(tmp_path, **changes)
    with pytest.raises(ProfileError, match=field) as err:
        load_profile(str(path))
    assert str(path) in str(err.value)


def test_a_profile_name_too_long_for_the_diagnostics_is_refused(tmp_path: Path) -> None:
    """A name of more than 64 characters (a file's stem by default) made every observer drop
    the agent's diagnostics ("Expected str of length <= 64 - at $.vehicle")."""
    long_stem = tmp_path / ("q" * (MAX_PROFILE_NAME + 1) + ".toml")
    long_stem.write_text(_profile_file(tmp_path).read_text())
    with pytest.raises(ProfileError, match=f"must be 1 to {MAX_PROFILE_NAME} characters, got 65") as err:
        load_profile(str(long_stem))
    assert str(long_stem) in str(err.value)
    named = _profile_file(tmp_path, name=f'"{"n" * (MAX_PROFILE_NAME + 5)}"')
    with pytest.raises(ProfileError, match="got 69"):
        load_profile(str(named))
    with pytest.raises(ProfileError, match="got 0"):
        load_profile(str(_profile_file(tmp_path, name='""')))
    fits = load_profile(str(_profile_file(tmp_path, name=f'"{"n" * MAX_PROFILE_NAME}"')))
    diag = wire.Diagnostics(role="agent", id=1, rejected=[], vehicle=fits.name)
    assert msgspec.msgpack.decode(msgspec.msgpack.encode(diag), type=wire.Diagnostics).vehicle == fits.name


def test_not_toml_and_unknown_names_are_refused(tmp_path: Path) -> None:
    bad = tmp_path / "broken.toml"
    bad.write_text("mass = = 1\n")
    with pytest.raises(ProfileError, match="not TOML"):
        load_profile(str(bad))
    with pytest.raises(ProfileError, match="neither a shipped profile"):
        load_profile("hummingbird")
    with pytest.raises(ProfileError, match="cannot read"):
        load_profile(str(tmp_path / "missing.toml"))
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(ProfileError, match=f"vehicle profile {latin}: not UTF-8 text"):
        load_profile(str(latin))


@pytest.mark.parametrize(
    "main",
    [
        lambda a: agent_cli.main(["--id", "1", *a]),
        lambda a: world_cli.main(["--agents", "2", *a]),
        lambda a: operator_cli.main(["sim", "--agents", "2", *a]),
        lambda a: operator_cli.main(["up", "--agents", "2", *a]),
    ],
    ids=["uav-agent", "uav-world", "operator sim", "operator up"],
)
def test_every_command_refuses_a_bad_file_before_it_starts(
    main: object, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _profile_file(tmp_path, max_thrust="0.4")
    with pytest.raises(SystemExit) as exit_:
        main(["--vehicle", str(path)])  # type: ignore[operator]
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "max_thrust" in err and "cannot lift the weight" in err


def _python_control_gains(vehicle: VehicleParams, w: LqrWeights) -> np.ndarray:
    a, b = (np.asarray(m) for m in linear_model(vehicle))
    a_aug = np.block([[a, np.zeros((6, 3))], [np.eye(3, 6), np.zeros((3, 3))]])
    b_aug = np.vstack([b, np.zeros((3, 4))])
    k, _, _ = control.lqr(a_aug, b_aug, np.diag(w.q), np.diag(w.r))
    return np.asarray(k)


def test_the_lqr_is_designed_for_the_profile() -> None:
    w = LqrWeights()
    cf, mambo = design_lqr(w, CRAZYFLIE), design_lqr(w, MAMBO)
    k_cf = np.hstack([np.asarray(cf.k_state), np.asarray(cf.k_int)])
    k_mambo = np.hstack([np.asarray(mambo.k_state), np.asarray(mambo.k_int)])
    np.testing.assert_allclose(k_cf, _python_control_gains(CRAZYFLIE, w), rtol=1e-9, atol=1e-12)
    # The thrust row scales with the mass (z'' = T / m); the attitude rows do not depend on it.
    assert abs(k_cf[3, 2] - k_mambo[3, 2]) > 0.1 * abs(k_mambo[3, 2])
    np.testing.assert_allclose(k_cf[0:2], k_mambo[0:2], rtol=1e-9, atol=1e-12)


def test_a_mixed_fleet_flies_the_masses_given() -> None:
    profiles = fleet_profiles(["crazyflie", "2=mambo", "4=mambo"], 4)
    assert [v.mass for v in profiles] == [0.027, 0.063, 0.027, 0.063]
    assert fleet_summary(profiles) == "1, 3 crazyflie (0.027 kg); 2, 4 mambo (0.063 kg)"
    world = World(WorldConfig(agents=4, vehicle=profiles))
    # 0.4 N lifts a Crazyflie (0.26 N weight), not a Mambo (0.62 N).
    for _ in range(100):
        for vid in world.ids:
            world.apply_control(vid, (0.0, 0.0, 0.0, 0.4))
        world.step()
    z = world.fleet.pos[:, 2]
    assert z[0] > 0.05 and z[2] > 0.05
    assert z[1] == 0.0 and z[3] == 0.0
    # Climbing at (T / m - g): the Crazyflie's mass, not the Mambo's.
    assert world.fleet.vel[0, 2] == pytest.approx((0.4 / 0.027 - G) * 100 * world.dt, rel=0.02)
    assert [s for s in world.status] == [VehicleStatus.FLYING, VehicleStatus.LANDED] * 2


def test_fleet_syntax_errors_name_the_vehicle() -> None:
    with pytest.raises(ProfileError, match="no vehicle 5 in a fleet of 4"):
        fleet_profiles(["5=mambo"], 4)
    with pytest.raises(ProfileError, match="vehicle 2 was given a profile already"):
        fleet_profiles(["2=mambo", "2=crazyflie"], 4)
    with pytest.raises(ValueError, match="3 vehicle profiles for 4"):
        WorldConfig(agents=4, vehicle=(MAMBO,) * 3)


def test_a_crazyflie_swarm_that_knows_it_holds_its_altitude() -> None:
    tl = paper_scenario_2()
    r = simulate(SimSpec(agents=4, timeline=tl, duration=tl[-1][0] + 10.0, vehicle=CRAZYFLIE))
    t, z = np.asarray(r.times), r.positions_array()[:, :, 2]
    formed = np.array([all(m is AgentMode.IN_FORMATION for m in ms) for ms in r.modes])
    after = formed & (t > tl[0][0] + 5.0)
    assert after.sum() > 100
    assert np.abs(z[after] - 0.8).max() < 0.05


def test_an_agent_that_believes_a_mambo_on_a_crazyflie_stops_climbing_and_lands() -> None:
    """Lighter than believed: 0.35 N of excess thrust would hover it 3.8 m too high. The
    altitude bound catches it below 1.5 m and the mass-free descent lands it."""
    tl = paper_scenario_2()
    spec = SimSpec(agents=4, timeline=tl, duration=25.0, vehicle=MAMBO, world_vehicle=CRAZYFLIE)
    r = simulate(spec)
    z = r.positions_array()[:, :, 2]
    assert z.max() < 1.5
    assert all(m is AgentMode.LANDED for m in r.modes[-1])
    assert all(s is VehicleStatus.LANDED for s in r.status[-1])


def test_the_altitude_fault_is_reported() -> None:
    c = _agent(MAMBO)
    m = Measurement(t=0.0, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), airborne=False)
    c.step(0.0, m, {})
    assert c.fault is None
    up = Measurement(t=0.01, pos=(0.0, 0.0, 0.9), vel=(0.0, 0.0, 3.0), airborne=True)
    out = c.step(0.01, up, {})
    assert c.fault is not None and "above its reference" in c.fault and "mambo" in c.fault
    assert c.mode is AgentMode.LANDING
    assert out.u is not None and out.u[3] < MAMBO.hover_thrust  # descending, whatever it weighs


def test_a_landing_from_hover_is_not_taken_for_a_lighter_vehicle() -> None:
    """On a landing the altitude reference runs down at 0.5 m/s to below the ground, ahead
    of the vehicle, which comes down after it: a Mambo falls more than the altitude bound
    behind it, and that is no altitude fault."""
    world = World(WorldConfig(agents=1, vehicle=(MAMBO,)))
    c = _agent(MAMBO)
    t, lowest_gap = 0.0, 0.0
    for k in range(6000):
        t = k * 0.01
        if k == 2000:
            assert c.mode is AgentMode.HOVERING
            c.request_landing()
        m = world.measurement(1)
        out = c.step(
            t, Measurement(t=m.t, pos=m.pos, vel=m.vel, airborne=m.status is VehicleStatus.FLYING), {}
        )
        if out.u is not None:
            world.apply_control(1, out.u)
        world.advance(5)
        if out.state is not None and c.mode is AgentMode.LANDING:
            lowest_gap = max(lowest_gap, m.pos[2] - out.state.ref[2])
        if out.done:
            break
    assert out.done and c.mode is AgentMode.LANDED
    assert lowest_gap > 0.5  # the reference did run more than the bound ahead of the vehicle
    assert c.fault is None


def test_an_agent_that_believes_a_crazyflie_on_a_mambo_stays_on_the_ground() -> None:
    """Heavier than believed: the Crazyflie's 0.60 N cannot lift a Mambo's 0.62 N."""
    tl = paper_scenario_2()
    r = simulate(SimSpec(agents=2, timeline=tl, duration=8.0, vehicle=CRAZYFLIE, world_vehicle=MAMBO))
    assert r.positions_array()[:, :, 2].max() == 0.0
    assert all(m is AgentMode.TAKING_OFF for m in r.modes[-1])


def _agent(vehicle: VehicleParams) -> AgentController:
    return AgentController(AgentConfig(id=1, vehicle=vehicle))


def test_a_take_off_that_does_not_leave_the_ground_is_reported() -> None:
    c = _agent(CRAZYFLIE)
    m = Measurement(t=0.0, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), airborne=False)
    t = 0.0
    while t < TAKEOFF_TIMEOUT + 0.5:
        c.step(t, msgspec.structs.replace(m, t=t), {})
        assert t > TAKEOFF_TIMEOUT or c.fault is None
        t += 0.01
    assert c.fault is not None and "still on the ground" in c.fault and "crazyflie" in c.fault
    c.step(t, Measurement(t=t, pos=(0.0, 0.0, 0.1), vel=(0.0, 0.0, 0.5), airborne=True), {})
    assert c.fault is None


def test_the_scenario_report_shows_the_altitude_error_beside_the_spacing() -> None:
    from uavswarm.core.formation import Formation, Shape
    from uavswarm.core.types import FormationCommand, Truth, VehicleTruth
    from uavswarm.operator.verdict import Phase, evaluate

    cmd = FormationCommand(epoch=1, formation=Formation(Shape.CIRCLE, 0.8, 0.0, altitude=0.8))
    heights = (0.80, 0.83, 0.87)  # the last one 7 cm high

    def truth(t: float) -> Truth:
        vehicles = tuple(
            VehicleTruth(
                id=i + 1, pos=(0.8 * (i - 1), 0.0, z), vel=(0.0, 0.0, 0.0), status=VehicleStatus.FLYING
            )
            for i, z in enumerate(heights)
        )
        return Truth(t=t, vehicles=vehicles, links=())

    report = evaluate(
        "test", [Phase(start=0.0, end=10.0, command=cmd)], [(t, truth(t)) for t in (8.0, 9.5)], []
    )
    assert report.phases[0].altitude_error == pytest.approx(0.07)
    assert "alt err" in report.render() and "0.070" in report.render()


def test_up_names_the_flag_of_a_bad_vehicle_id(capsys: pytest.CaptureFixture[str]) -> None:
    for flag in ("--vehicle", "--world-vehicle"):
        with pytest.raises(SystemExit) as exit_:
            operator_cli.main(["up", "--agents", "2", flag, "5=crazyflie"])
        assert exit_.value.code == 2
        assert f"{flag} 5=crazyflie: no vehicle 5 in a fleet of 2" in capsys.readouterr().err
