# TLS with mutual authentication for deploy/docker-compose.yml (an override file):
#   ./gen-certs.sh                      # once: deploy/certs/{ca,router,coordinator,agent,tracker,service,client}.*
#   sudo chown 10001:10001 certs/coordinator.key certs/agent.key certs/tracker.key certs/service.key
#   export COMPOSE_FILE=docker-compose.yml:docker-compose.tls.yml
#   docker compose up -d --scale agent=4 --scale tracker=4 router agent tracker
#   docker compose up --exit-code-from coordinator coordinator
# The router then listens on tls/0.0.0.0:7443 only and rejects any session without a
# certificate signed by certs/ca.crt; every service gets its own key as a secret
# (/run/secrets/client.key). ca.key is never mounted. Also usable with docker-stack.yml:
#   docker stack deploy -c docker-stack.yml -c docker-compose.tls.yml mapp
#
#   MAPP_CERTS               folder with the certificates and keys (./certs)
#   MAPP_ROUTER_CONFIG       /etc/zenoh/router-tls.json5, or router-tls-acl.json5 to also
#                            restrict keys to mapp/<run>/** for the run's certificates
#   MAPP_ZENOH_CONNECT_TLS   endpoint(s) of the processes (tls/router:7443); the host name
#                            must be a subjectAltName of certs/router.crt
# The TLS port of the router is published by docker-compose.ports.yml (MAPP_ROUTER_TLS_PORT).
# A client of the service from outside presents the `client` certificate:
#   mapp submit scenario1-8 --connect tls/HOST:7443 --config client-tls.json5 (its paths
#   pointed at certs/ca.crt, certs/client.crt, certs/client.key)
version: "3.8"

services:
  router:
    command: -c ${MAPP_ROUTER_CONFIG:-/etc/zenoh/router-tls.json5} ${ZENOH_ROUTER_ARGS:-}
    secrets:
      - ca.crt
      - router.crt
      - source: router.key
        mode: 0400

  coordinator:
    environment:
      MAPP_ZENOH_CONNECT: ${MAPP_ZENOH_CONNECT_TLS:-tls/router:7443}
      MAPP_ZENOH_CONFIG: /etc/mapp/zenoh/client-tls.json5
    secrets:
      - ca.crt
      - source: coordinator.crt
        target: client.crt
      - source: coordinator.key
        target: client.key
        uid: "10001"
        gid: "10001"
        mode: 0400

  agent:
    environment:
      MAPP_ZENOH_CONNECT: ${MAPP_ZENOH_CONNECT_TLS:-tls/router:7443}
      MAPP_ZENOH_CONFIG: /etc/mapp/zenoh/client-tls.json5
    secrets:
      - ca.crt
      - source: agent.crt
        target: client.crt
      - source: agent.key
        target: client.key
        uid: "10001"
        gid: "10001"
        mode: 0400

  tracker:
    environment:
      MAPP_ZENOH_CONNECT: ${MAPP_ZENOH_CONNECT_TLS:-tls/router:7443}
      MAPP_ZENOH_CONFIG: /etc/mapp/zenoh/client-tls.json5
    secrets:
      - ca.crt
      - source: tracker.crt
        target: client.crt
      - source: tracker.key
        target: client.key
        uid: "10001"
        gid: "10001"
        mode: 0400

  service:
    environment:
      MAPP_ZENOH_CONNECT: ${MAPP_ZENOH_CONNECT_TLS:-tls/router:7443}
      MAPP_ZENOH_CONFIG: /etc/mapp/zenoh/client-tls.json5
    secrets:
      - ca.crt
      - source: service.crt
        target: client.crt
      - source: service.key
        target: client.key
        uid: "10001"
        gid: "10001"
        mode: 0400

secrets:
  ca.crt:
    file: ${MAPP_CERTS:-./certs}/ca.crt
  router.crt:
    file: ${MAPP_CERTS:-./certs}/router.crt
  router.key:
    file: ${MAPP_CERTS:-./certs}/router.key
  coordinator.crt:
    file: ${MAPP_CERTS:-./certs}/coordinator.crt
  coordinator.key:
    file: ${MAPP_CERTS:-./certs}/coordinator.key
  agent.crt:
    file: ${MAPP_CERTS:-./certs}/agent.crt
  agent.key:
    file: ${MAPP_CERTS:-./certs}/agent.key
  tracker.crt:
    file: ${MAPP_CERTS:-./certs}/tracker.crt
  tracker.key:
    file: ${MAPP_CERTS:-./certs}/tracker.key
  service.crt:
    file: ${MAPP_CERTS:-./certs}/service.crt
  service.key:
    file: ${MAPP_CERTS:-./certs}/service.key
