# Publishes the router's ports on the host (an override of its own, so that the stack also
# runs with host networking, docker-compose.host.yml, where published ports are impossible):
#   docker compose -f docker-compose.yml -f docker-compose.ports.yml up -d router ...
#   mapp submit scenario1-8 --wait --connect tcp/127.0.0.1:7447   # from the host
#   MAPP_ROUTER_BIND         host address the ports are published on (127.0.0.1; 0.0.0.0 to
#                            let other hosts in)
#   MAPP_ROUTER_PORT         host port of the plain TCP listener (7447)
#   MAPP_ROUTER_TLS_PORT     host port of the TLS listener of docker-compose.tls.yml (7443)
version: "3.8"

services:
  router:
    ports:
      - "${MAPP_ROUTER_BIND:-127.0.0.1}:${MAPP_ROUTER_PORT:-7447}:7447"
      - "${MAPP_ROUTER_BIND:-127.0.0.1}:${MAPP_ROUTER_TLS_PORT:-7443}:7443"
