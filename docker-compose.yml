# The world, four agents and a zenoh router; the operator is a run-once service.
#
#   docker compose up -d                     router, world, agent-1 .. agent-4
#   docker compose run --rm operator set-formation line --alpha 0.785
#   docker compose run --rm operator scenario paper-2 --agents 4
#   docker compose run --rm operator status
#   docker compose down                      (agents land first: SIGTERM, 20 s grace)
#
# The agents depend on the world as well as on the router: compose stops a service's
# dependents before it, so on `down` each agent lands, its vehicle still simulated,
# before the world stops.
#
# zenoh's multicast scouting does not cross Docker's bridge to the host, so every
# service connects to the router explicitly: ZENOH_CONFIG names the zenoh
# configuration file, deploy/zenoh/router-client.json5 (client of tcp/router:7447).
# Without the router, peers that find each other by multicast on the compose network:
#
#   ZENOH_CONFIG=deploy/zenoh/lan-peer.json5 docker compose up -d --no-deps world agent-1 agent-2 agent-3 agent-4
#
# More agents: copy an agent service (with its depends_on) with the next --id and raise
# the world's --agents.
# tests/system/test_netns.py runs each service's command, as `docker compose config`
# resolves it, in its own network namespace (no Docker engine needed).
name: uavswarm

x-uav: &uav
  build: .
  image: uavswarm:dev
  working_dir: /app
  environment:
    ZENOH_CONFIG: ${ZENOH_CONFIG:-deploy/zenoh/router-client.json5}
  depends_on: [router]
  restart: on-failure
  stop_grace_period: 20s

services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["-l", "tcp/0.0.0.0:7447"]
    ports: ["127.0.0.1:7447:7447"]
    restart: unless-stopped

  world:
    <<: *uav
    command: ["uav-world", "--agents", "4", "--layout", "paper"]

  agent-1:
    <<: *uav
    depends_on: [router, world]
    command: ["uav-agent", "--id", "1"]

  agent-2:
    <<: *uav
    depends_on: [router, world]
    command: ["uav-agent", "--id", "2"]

  agent-3:
    <<: *uav
    depends_on: [router, world]
    command: ["uav-agent", "--id", "3"]

  agent-4:
    <<: *uav
    depends_on: [router, world]
    command: ["uav-agent", "--id", "4"]

  operator:
    <<: *uav
    profiles: ["operator"]
    entrypoint: ["operator"]
    command: ["status"]
    restart: "no"
