# The router from the mapp image instead of zenohd (eclipse/zenoh): `python -m
# common.wire.router`, the eclipse-zenoh package in router mode with the same config files.
# For a machine that cannot pull eclipse/zenoh (no registry); put it last:
#   docker compose -f docker-compose.yml -f docker-compose.host.yml -f docker-compose.pyrouter.yml up -d router
#   with TLS, also set MAPP_ROUTER_CONFIG=/etc/zenoh/router-tls.json5 (or router-tls-acl.json5)
version: "3.8"

services:
  router:
    image: ${MAPP_IMAGE:-mapp:latest}
    command: >-
      python -m common.wire.router -c ${MAPP_ROUTER_CONFIG:-/etc/zenoh/router.json5}
      ${ZENOH_ROUTER_ARGS:-}
