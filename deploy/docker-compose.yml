# mapp with Docker Compose: a zenoh router, the coordinator, agents and trackers, and the
# planning service (`mapp serve`) with its warm pool.
#
# One host, one run (from deploy/):
#   docker compose build
#   docker compose up -d --scale agent=4 --scale tracker=4 router agent tracker
#   docker compose up --exit-code-from coordinator coordinator   # its own up: see README.md
# The planning service (agents and trackers join its warm pool instead of one run):
#   MAPP_SERVICE=service docker compose up -d --scale agent=8 --scale tracker=8 router service agent tracker
#   mapp submit scenario1-8 --wait --connect tcp/HOST:7447     # from outside: add -f docker-compose.ports.yml
# Compose per host (router mesh; see README.md): on the other hosts
#   ZENOH_ROUTER_ARGS="-e tcp/HOST-A:7447" docker compose up --scale agent=4 router agent tracker
# Publishing the port of the router on the host: add -f docker-compose.ports.yml; host networking
# instead: -f docker-compose.host.yml. TLS / mutual TLS: add -f docker-compose.tls.yml.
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
#   MAPP_SERVICE             agents and trackers join the warm pool of this `mapp serve` (the
#                            `service` service's id, `service`) instead of one run (empty)
#   MAPP_ROUTER_BIND         with docker-compose.ports.yml: host address the port of the router is
#                            published on (127.0.0.1; 0.0.0.0 to let other hosts in)
#   MAPP_ROUTER_PORT         with docker-compose.ports.yml: host port of the router (7447)
#   MAPP_IMAGE               tag of the mapp image built from deploy/Dockerfile (mapp:latest)
#   RUST_LOG                 zenohd log level (info)
version: "3.8"

x-mapp: &mapp
  image: ${MAPP_IMAGE:-mapp:latest}
  init: true
  environment:
    MAPP_RUN_ID: ${MAPP_RUN_ID:-demo}
    MAPP_SERVICE: ${MAPP_SERVICE:-}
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
    # no ports here: docker-compose.ports.yml publishes them (and docker-compose.host.yml
    # runs everything on the host's network instead)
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

  # the planning service: a job queue over the warm pool of agents and trackers that join it
  # (MAPP_SERVICE=service); jobs, progress and results in the mapp-state volume
  service:
    <<: *mapp
    # (it joins the router at MAPP_ZENOH_CONNECT with MAPP_ZENOH_CONFIG, as the workers do)
    command: >-
      mapp serve --agents 0 --trackers 0 --state /data/state
      --agent-wait ${MAPP_AGENT_WAIT:-120}
    volumes:
      - ./zenoh:/etc/mapp/zenoh:ro
      - mapp-state:/data/state
    restart: unless-stopped

  # interchangeable workers: one per robot, extra ones are spares (--scale agent=N); the one
  # service that builds the image (once) for all the others
  agent:
    <<: *mapp
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    command: ["mapp-agent"]
    restart: on-failure

  # robot tracking processes (--scale tracker=N)
  tracker:
    <<: *mapp
    command: ["mapp-tracker"]
    restart: on-failure

volumes:
  mapp-out:
  mapp-state:

