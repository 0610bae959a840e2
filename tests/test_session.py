"""The zenoh configuration keeps every packet on this machine unless told otherwise."""

from __future__ import annotations

import argparse
import json

import pytest

from uavswarm.common.session import (
    NetworkOptions,
    add_network_arguments,
    as_argv,
    build_config,
    options_from_args,
)


def test_default_config_stays_on_loopback() -> None:
    cfg = build_config(NetworkOptions())
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(cfg.get_json("scouting/multicast/interface")) == "lo"
    assert json.loads(cfg.get_json("mode")) == "peer"


def test_flags_layer_over_defaults() -> None:
    opts = NetworkOptions(connect=("tcp/127.0.0.1:7447",), no_multicast=True, lease_ms=1000)
    cfg = build_config(opts)
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("transport/link/tx/lease")) == 1000


def test_argv_round_trip() -> None:
    p = argparse.ArgumentParser()
    add_network_arguments(p)
    opts = NetworkOptions(swarm="lab", connect=("tcp/127.0.0.1:1",), lease_ms=500, no_multicast=True)
    assert options_from_args(p.parse_args(as_argv(opts))) == opts


def test_bad_lease_rejected() -> None:
    p = argparse.ArgumentParser()
    add_network_arguments(p)
    with pytest.raises(ValueError, match="lease"):
        options_from_args(p.parse_args(["--lease-ms", "5"]))
