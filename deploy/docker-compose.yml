# mapp with Docker Compose: a zenoh router, the coordinator, agents and trackers.
#
# One host, one run (from deploy/):
#   docker compose build
#   docker compose up -d --scale agent=4 --scale tracker=4 router agent tracker
#   docker compose up --exit-code-from coordinator coordinator   # its own up: see README.md
# Compose per host (router mesh; see README.md): on the other hosts
#   ZENOH_ROUTER_ARGS="-e tcp/HOST-A:7447" docker compose up --scale agent=4 router agent tracker
# TLS / mutual TLS: add -f docker-compose.tls.yml (README.md).
#
# Everything is set through environment variables (or a .env file next to this file):
#   MAPP_RUN_ID              run id shared by all processes of a run           (demo)
#   SCENARIO                 built-in scenario name or a path in the container (scenario1-4)
#   MAPP_COORDINATOR_ARGS    extra mapp-coordinator flags, e.g. "--seed 7 --schedule parallel"
#   MAPP_AGENT_WAIT          seconds the coordinator waits for an agent per robot (120)
#   MAPP_AGENT_IDLE_TIMEOUT  seconds an agent/tracker waits for a coordinator before exiting (300)
#   MAPP_ZENOH_CONNECT       zenoh endpoint(s) of the processes, comma separated (tcp/router:7447)
#   MAPP_ZENOH_CONFIG        zenoh config file of the processes (/etc/mapp/zenoh/client.json5)
#   MAPP_ROUTER_CONFIG       zenoh config file of the router (/etc/zenoh/router.json5; also
#                            router-acl.json5, router-tls.json5, router-tls-acl.json5)
#   ZENOH_ROUTER_ARGS        extra zenohd flags, e.g. "-e tcp/host-b:7447" to join a router mesh
#   MAPP_ROUTER_BIND         host address the router's port is published on (127.0.0.1;
#                            0.0.0.0 to let other hosts in)
#   MAPP_ROUTER_PORT         host port of the router (7447)
#   MAPP_IMAGE               tag of the mapp image built from deploy/Dockerfile (mapp:latest)
#   RUST_LOG                 zenohd log level (info)
version: "3.8"

x-mapp: &mapp
  image: ${MAPP_IMAGE:-mapp:latest}
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  init: true
  environment:
    MAPP_RUN_ID: ${MAPP_RUN_ID:-demo}
    MAPP_ZENOH_CONNECT: ${MAPP_ZENOH_CONNECT:-tcp/router:7447}
    MAPP_ZENOH_CONFIG: ${MAPP_ZENOH_CONFIG:-/etc/mapp/zenoh/client.json5}
    MAPP_AGENT_IDLE_TIMEOUT: ${MAPP_AGENT_IDLE_TIMEOUT:-300}
  volumes:
    # client.json5, client-tls.json5 (read-only; no keys live in this folder)
    - ./zenoh:/etc/mapp/zenoh:ro
  depends_on:
    - router

services:
  # zenohd, pinned to the version of the eclipse-zenoh Python package (1.10.2)
  router:
    image: eclipse/zenoh:1.10.2
    init: true
    command: -c ${MAPP_ROUTER_CONFIG:-/etc/zenoh/router.json5} ${ZENOH_ROUTER_ARGS:-}
    environment:
      RUST_LOG: ${RUST_LOG:-info}
    volumes:
      # router.json5, router-acl.json5, router-tls.json5, router-tls-acl.json5
      - ./zenoh:/etc/zenoh:ro
    ports:
      - "${MAPP_ROUTER_BIND:-127.0.0.1}:${MAPP_ROUTER_PORT:-7447}:7447"
    restart: unless-stopped

  # plans one run and has the trackers execute it (unless --no-track), writes
  # /data/out/RUN/{plan.json,report.json,checkpoint.json,paths.png,convergence.png,execution.png}
  coordinator:
    <<: *mapp
    command: >-
      mapp-coordinator ${SCENARIO:-scenario1-4}
      --out /data/out/${MAPP_RUN_ID:-demo}
      --agent-wait ${MAPP_AGENT_WAIT:-120}
      ${MAPP_COORDINATOR_ARGS:-}
    volumes:
      - ./zenoh:/etc/mapp/zenoh:ro
      - mapp-out:/data/out
    restart: "no"

  # interchangeable workers: one per robot, extra ones are spares (--scale agent=N)
  agent:
    <<: *mapp
    command: ["mapp-agent"]
    restart: on-failure

  # robot tracking processes (--scale tracker=N)
  tracker:
    <<: *mapp
    command: ["mapp-tracker"]
    restart: on-failure

volumes:
  mapp-out:

